"""Fast CPU tests of the hybrid SAC policy: maps, targets, augmentation, replay, files, learning runs."""

from __future__ import annotations

import math
import re
import types

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from picking.action_space import ACTION_DIMS, HEIGHTMAP_SHAPE, Primitive, denormalize, normalize, pixel_to_xy
from picking.perception import object_pixels
from picking.policies.hybrid_sac import (
    HybridSAC,
    HybridSACConfig,
    PixelEncoder,
    ReplayMemory,
    augment_batch,
    load_policy,
    load_training_state,
    save_policy,
    save_training_state,
)
from picking.policies.hybrid_sac.configuration import PAPER
from picking.policies.hybrid_sac.model import FCN, PRIMITIVES, encode_actions
from picking.policies.hybrid_sac.policy import HybridSACPolicy
from picking.policies.hybrid_sac.search import search_grid
from picking.primitives import Action

torch.set_num_threads(1)  # the machine is shared: 2 threads collapse under contention

SMALL = (16, 20)  # heightmap grid of the learning-run tests (the FCN is size-agnostic)


def paper_config(**overrides) -> HybridSACConfig:
    """small_config with the paper's choice wherever ours departs (configuration.PAPER)."""
    return small_config(**{**PAPER, **overrides})


def small_config(**overrides) -> HybridSACConfig:
    values = dict(heightmap_shape=SMALL, batch_size=4, actor_pixels=8, seed=3)
    values.update(overrides)
    return HybridSACConfig(**values)


def random_heightmap(rng: np.random.Generator, shape=HEIGHTMAP_SHAPE) -> np.ndarray:
    hm = np.zeros((4, *shape), np.float32)
    hm[:3] = rng.random((3, *shape)) * 0.2
    for _ in range(int(rng.integers(1, 4))):
        r, c = int(rng.integers(0, shape[0] - 3)), int(rng.integers(0, shape[1] - 3))
        hm[:3, r : r + 4, c : c + 4] = rng.random((3, 1, 1))
        hm[3, r : r + 4, c : c + 4] = rng.uniform(0.02, 0.06)
    return hm


def filled_replay(n: int, shape=SMALL, seed: int = 0, success_rate: float = 0.3) -> ReplayMemory:
    rng = np.random.default_rng(seed)
    memory = ReplayMemory(capacity=max(n, 1), heightmap_shape=shape, seed=seed)
    for _ in range(n):
        p = Primitive(int(rng.integers(2)))
        mask = rng.random((2, *shape)) < 0.7
        memory.add(
            random_heightmap(rng, shape),
            p,
            (int(rng.integers(shape[0])), int(rng.integers(shape[1]))),
            rng.uniform(-1, 1, ACTION_DIMS[p]),
            float(rng.random() < success_rate),
            random_heightmap(rng, shape),
            bool(rng.random() < 0.2),
            int(rng.integers(3)),
            next_masks=mask,
        )
    return memory


def fixed_batches(n: int, batch_size: int = 4, seed: int = 0) -> list[dict[str, np.ndarray]]:
    memory = filled_replay(24, seed=seed)
    return [memory.sample(batch_size) for _ in range(n)]


def state_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# ---------------------------------------------------------------------------------------------- maps
def test_map_shapes_and_critic_at_matches_map():
    agent = HybridSAC(HybridSACConfig(use_bf16=False))
    x = torch.as_tensor(np.stack([random_heightmap(np.random.default_rng(s)) for s in range(2)]))
    for t in range(agent.horizon):
        for p in (Primitive.GRASP, Primitive.SHIFT):
            fcn = agent.networks.fcn(t, p)
            with torch.no_grad():
                out = fcn(x)
                d = ACTION_DIMS[p]
                assert out["embedding"].shape == (2, 64 + 3 * agent.config.orientation_features, 60, 80)
                assert out["action"].shape == (2, d, 60, 80)
                assert out["mean"].shape == out["log_std"].shape == (2, d, 60, 80)
                assert out["log_prob"].shape == (2, 60, 80)
                assert out["q"].shape == (2, 1, 60, 80)
                assert float(out["action"].abs().max()) <= 1.0
                pixels = torch.tensor([[3, 70], [59, 0]])
                actions = out["action"][torch.arange(2), :, pixels[:, 0], pixels[:, 1]]
                at = fcn.critic_at(x, pixels, actions)
                assert at.shape == (2,)
                expected = out["q"][torch.arange(2), 0, pixels[:, 0], pixels[:, 1]]
                torch.testing.assert_close(at, expected, rtol=1e-4, atol=1e-5)
    maps = agent.predict_maps(x, t=1)
    assert maps[Primitive.SHIFT]["q"].shape == (2, 60, 80)
    assert float(maps[Primitive.GRASP]["q"].min()) >= 0.0 and float(maps[Primitive.GRASP]["q"].max()) <= 1.0


def test_encoder_keeps_odd_sizes():
    with torch.no_grad():
        assert PixelEncoder()(torch.zeros(1, 4, 61, 83)).shape == (1, 64, 61, 83)
        assert PixelEncoder(out_channels=32, width=32)(torch.zeros(1, 4, 61, 83)).shape == (1, 32, 61, 83)


def test_a_narrower_network_is_built_saved_and_loaded_at_its_size(tmp_path):
    """encoder_width and head_channels size every layer (the paper's 64 and 256 by default, which files that
    predate the fields had); the greedy decision's stacked encoder and the file keep the size."""
    config = small_config(use_bf16=False, seed=3, encoder_width=16, head_channels=32)
    agent = HybridSAC(config)
    fcn = agent.networks.fcn(0, Primitive.GRASP)
    assert fcn.encoder.conv_in.out_channels == 16 and fcn.encoder.rb2.conv2.out_channels == 64
    assert fcn.actor.layers[0].out_channels == 32 and fcn.critic.layers[0].out_channels == 32
    paper = HybridSAC(small_config(use_bf16=False, seed=3)).networks.fcn(0, Primitive.GRASP)
    assert paper.encoder.conv_in.out_channels == 64 and paper.critic.layers[0].out_channels == 256
    path = tmp_path / "narrow.pt"
    save_policy(path, agent)
    loaded = load_policy(path, use_bf16=False)
    assert (loaded.config.encoder_width, loaded.config.head_channels) == (16, 32)
    hm = random_heightmap(np.random.default_rng(1), SMALL)
    a, b = agent.act(hm, t=0), loaded.act(hm, t=0)
    assert (a.primitive, a.row, a.col) == (b.primitive, b.row, b.col)
    assert HybridSACConfig.from_dict({}).encoder_width == 64  # a file without the fields: the paper's size


def test_squashed_gaussian_log_prob_matches_change_of_variables():
    from picking.policies.hybrid_sac import squashed_gaussian

    mean, log_std = torch.tensor([[0.3, -1.0]]), torch.tensor([[-0.5, 0.2]])
    g = torch.Generator().manual_seed(0)
    action, log_prob = squashed_gaussian(mean, log_std, False, g)
    u = torch.atanh(action.double())
    normal = torch.distributions.Normal(mean.double(), log_std.double().exp())
    expected = (normal.log_prob(u) - torch.log(1 - action.double() ** 2)).sum(-1)
    torch.testing.assert_close(log_prob.double(), expected, rtol=1e-4, atol=1e-4)


# ---------------------------------------------------------------------------------------------- targets
def _constant_last_critic(agent: HybridSAC, q_grasp: float, q_shift: float) -> None:
    """Makes Phi_{H-1} output Q = q_grasp / q_shift at every pixel (critic's last layer: zero weight)."""
    with torch.no_grad():
        for p, q in ((Primitive.GRASP, q_grasp), (Primitive.SHIFT, q_shift)):
            last = agent.networks.fcn(agent.horizon - 1, p).critic.layers[-1]
            last.weight.zero_()
            last.bias.fill_(math.log(q / (1 - q)))


def test_bellman_targets_use_next_networks_max_q():
    agent = HybridSAC(paper_config(use_bf16=False, rotation_augmentation=False))
    _constant_last_critic(agent, 0.7, 0.4)
    batch = agent._to_torch(fixed_batches(1)[0])
    batch["reward"] = torch.tensor([1.0, 0.0, 1.0, 0.0])
    batch["done"] = torch.tensor([False, False, True, True])
    ys = agent.targets(batch)
    torch.testing.assert_close(ys[1], batch["reward"])  # t = H: y = r
    torch.testing.assert_close(ys[0], torch.tensor([1 + 0.99 * 0.7, 0.99 * 0.7, 1.0, 0.0]))
    # no feasible grasp pixel in s' -> the max comes from the shift map; nothing feasible -> 0
    batch["next_mask"][:, Primitive.GRASP] = False
    batch["next_mask"][0] = False
    batch["done"][:] = False
    torch.testing.assert_close(agent.targets(batch)[0], torch.tensor([1.0, 0.99 * 0.4, 1 + 0.99 * 0.4, 0.99 * 0.4]))


def test_max_next_q_equals_max_of_predicted_maps():
    agent = HybridSAC(paper_config(use_bf16=False))
    batch = agent._to_torch(fixed_batches(1)[0])
    maps = agent.predict_maps(batch["next_heightmap"], t=1)
    qs = torch.stack([maps[p]["q"] for p in (Primitive.GRASP, Primitive.SHIFT)], dim=1)
    expected = qs.masked_fill(~batch["next_mask"], -math.inf).flatten(1).max(1).values
    torch.testing.assert_close(agent.max_next_q(batch["next_heightmap"], 1, batch["next_mask"]), expected)


def test_critic_losses_are_bce_at_last_step_and_mse_before():
    agent = HybridSAC(paper_config(use_bf16=False, rotation_augmentation=False))
    _constant_last_critic(agent, 0.7, 0.4)
    batch = agent._to_torch(fixed_batches(1, seed=5)[0])
    batch["primitive"] = torch.tensor([0, 0, 1, 1])
    batch["reward"] = torch.tensor([1.0, 0.0, 0.0, 1.0])
    batch["done"] = torch.zeros(4, dtype=torch.bool)
    ys = agent.targets(batch)
    train = torch.ones(4, dtype=torch.bool)
    for t in (0, 1):
        for p in (Primitive.GRASP, Primitive.SHIFT):
            fcn = agent.networks.fcn(t, p)
            sel = batch["primitive"] == int(p)
            with torch.no_grad():
                raw = fcn.critic_at(batch["heightmap"][sel], batch["pixel"][sel], batch["params"][sel, : ACTION_DIMS[p]])
            if t == 1:
                expected = F.binary_cross_entropy_with_logits(raw, batch["reward"][sel])
            else:
                expected = F.mse_loss(raw, batch["reward"][sel] + 0.99 * 0.7)
            _, metrics, _ = agent._fcn_losses(t, p, fcn, batch, ys[t], train)
            assert metrics["critic_loss"] == pytest.approx(float(expected), rel=1e-5, abs=1e-6)


# ---------------------------------------------------------------------------------------------- augmentation
def _marked_batch(pixel, primitive, params_physical):
    hm = np.zeros((1, 4, *HEIGHTMAP_SHAPE), np.float32)
    r, c = pixel
    hm[0, :, r, c] = [1.0, 0.5, 0.25, 0.04]
    hm[0, 3, 0, 0] = 0.01  # a corner cell: rotated out of the grid by 90 deg
    params = np.zeros((1, 5), np.float32)
    d = ACTION_DIMS[primitive]
    params[0, :d] = normalize(primitive, np.asarray(params_physical))
    return {
        "heightmap": torch.as_tensor(hm),
        "next_heightmap": torch.as_tensor(hm * 2),
        "next_mask": torch.as_tensor(hm[:, :2] > 0),
        "pixel": torch.tensor([pixel]),
        "primitive": torch.tensor([int(primitive)]),
        "params": torch.as_tensor(params),
    }


def test_rotation_by_90_degrees_moves_pixel_and_angles():
    # (39, 39) lies 9.5 cells along +x (rows) and -0.5 along y from the centre (29.5, 39.5) of the 60x80 grid;
    # a +90 deg turn about z maps +x to +y, so it lands 0.5 cells along +x and 9.5 along +y: (30, 49).
    grasp = [0.2, 0.3, 0.05]  # pitch, yaw, width
    out = augment_batch(_marked_batch((39, 39), Primitive.GRASP, grasp), theta=torch.tensor([math.pi / 2]))
    assert out["pixel"].tolist() == [[30, 49]]
    x, y = pixel_to_xy(39, 39)
    assert pixel_to_xy(30, 49) == pytest.approx((-y, x))  # Rz(90) (x, y) = (-y, x) in the bin frame
    hm, nxt = out["heightmap"][0], out["next_heightmap"][0]
    torch.testing.assert_close(hm[:, 30, 49], torch.tensor([1.0, 0.5, 0.25, 0.04]))
    torch.testing.assert_close(nxt[:, 30, 49], torch.tensor([2.0, 1.0, 0.5, 0.08]))
    assert float(hm[3].sum()) == pytest.approx(0.04)  # the corner cell left the grid, nothing else moved in
    assert float(hm[:, :, :10].abs().sum()) == 0.0  # columns rotated in from outside: height and colour 0
    assert bool(out["next_mask"][0, 0, 30, 49]) and int(out["next_mask"].sum()) == 2
    pitch, yaw, width = denormalize(Primitive.GRASP, out["params"][0, :3].numpy())
    # yaw 0.3 + pi/2 leaves [-pi/2, pi/2): the half-turn symmetry gives yaw - pi and a mirrored pitch
    assert yaw == pytest.approx(0.3 + math.pi / 2 - math.pi, abs=1e-5)
    assert pitch == pytest.approx(-0.2, abs=1e-5) and width == pytest.approx(0.05, abs=1e-6)

    shift = [0.1, -0.2, -0.5, 0.06, 0.4]  # roll, pitch, yaw, distance, direction
    out = augment_batch(_marked_batch((39, 39), Primitive.SHIFT, shift), theta=torch.tensor([math.pi / 2]))
    roll, pitch, yaw, distance, direction = denormalize(Primitive.SHIFT, out["params"][0].numpy())
    assert yaw == pytest.approx(-0.5 + math.pi / 2, abs=1e-5)  # stays inside the yaw range, no mirroring
    assert (roll, pitch) == pytest.approx((0.1, -0.2), abs=1e-5)
    assert direction == pytest.approx(0.4 + math.pi / 2, abs=1e-5)
    assert distance == pytest.approx(0.06, abs=1e-6)


def test_rotation_that_leaves_the_grid_is_refused_and_random_angles_keep_the_mark():
    # (59, 0) is a corner: +90 deg would put it at row 69 -> the forced angle falls back to 0
    out = augment_batch(_marked_batch((59, 0), Primitive.GRASP, [0.0, 0.0, 0.05]), theta=torch.tensor([math.pi / 2]))
    assert out["pixel"].tolist() == [[59, 0]] and float(out["rotation"][0]) == 0.0
    g = torch.Generator().manual_seed(0)
    for _ in range(10):
        batch = _marked_batch((20, 30), Primitive.SHIFT, [0.0, 0.0, 0.0, 0.05, 0.0])
        batch["heightmap"][0, :, 19:22, 29:32] = 1.0  # a 3x3 patch, so nearest sampling keeps it under the pixel
        out = augment_batch(batch, g)
        r, c = out["pixel"][0].tolist()
        assert 0 <= r < 60 and 0 <= c < 80
        assert float(out["heightmap"][0, 3, r, c]) == 1.0
        theta = float(out["rotation"][0])
        direction = denormalize(Primitive.SHIFT, out["params"][0].numpy())[4]
        assert math.cos(direction - theta) == pytest.approx(1.0, abs=1e-5)


def test_colour_jitter_turns_hues_keeps_grey_and_height_and_treats_both_heightmaps_alike():
    from picking.policies.hybrid_sac.processing import hue_matrices, jitter_colors
    red = torch.tensor([0.85, 0.2, 0.2], dtype=torch.float64)
    third = hue_matrices(torch.tensor([2 * math.pi / 3]))[0]
    assert torch.allclose(third @ red, torch.tensor([0.2, 0.85, 0.2], dtype=torch.float64), atol=1e-9)
    grey = torch.full((3,), 0.4, dtype=torch.float64)
    assert torch.allclose(hue_matrices(torch.tensor([1.0]))[0] @ grey, grey, atol=1e-9)
    batch = {"heightmap": torch.rand(64, 4, 6, 8), "next_heightmap": torch.rand(64, 4, 6, 8)}
    batch["next_heightmap"][:, :3] = batch["heightmap"][:, :3]  # the same colours before and after the action
    batch["heightmap"][:, :3, 0, 0] = torch.tensor([0.85, 0.2, 0.2])
    out = jitter_colors(batch, torch.Generator().manual_seed(0))
    for key in ("heightmap", "next_heightmap"):
        assert torch.equal(out[key][:, 3], batch[key][:, 3])  # height untouched
        assert float(out[key][:, :3].min()) >= 0.0 and float(out[key][:, :3].max()) <= 1.0
    assert torch.allclose(out["heightmap"][:, :3, 1:], out["next_heightmap"][:, :3, 1:])  # one draw per transition
    dominant = out["heightmap"][:, :3, 0, 0].argmax(dim=1)  # the red cell comes out red, green or blue
    assert set(dominant.tolist()) == {0, 1, 2}


# ---------------------------------------------------------------------------------------------- replay
def test_balanced_sampling_gives_half_successes():
    memory = filled_replay(40, success_rate=0.1, seed=1)
    assert 0 < memory.num_successes < 10
    for _ in range(5):
        batch = memory.sample(16)
        assert int((batch["reward"] > 0.5).sum()) == 8
    only_failures = filled_replay(10, success_rate=0.0)
    assert only_failures.sample(16)["reward"].sum() == 0 and len(only_failures.sample(16)["reward"]) == 16
    batch = memory.sample(16)
    assert batch["heightmap"].shape == (16, 4, *SMALL) and batch["heightmap"].dtype == np.float32
    assert batch["next_mask"].shape == (16, 2, *SMALL) and batch["params"].shape == (16, 5)


def test_replay_save_load_round_trip(tmp_path):
    memory = filled_replay(12)
    for _ in range(2):  # ring buffer: overwrites the oldest two
        memory.add(np.zeros((4, *SMALL)), Primitive.GRASP, (1, 2), [0.1, 0.2, 0.3], 1.0, np.ones((*SMALL, 4)), True, 1)
    path = tmp_path / "replay.npz"
    memory.save(path)
    assert not (tmp_path / "replay.npz.tmp").exists()
    loaded = ReplayMemory.load(path)
    assert len(loaded) == len(memory) == 12
    memory.demo[3] = True
    memory.save(path)
    loaded = ReplayMemory.load(path)
    for key in ("rgb", "height", "next_mask", "primitive", "pixel", "params", "reward", "done", "step", "demo"):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(memory, key))
    assert loaded.ptr == memory.ptr == 2
    a, b = memory.sample(6), loaded.sample(6)  # the sampling RNG travels with the file
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    smaller = ReplayMemory.load(path, capacity=5)  # keeps the newest five, oldest first
    assert len(smaller) == 5 and smaller.ptr == 0
    np.testing.assert_array_equal(smaller.reward, memory.reward[[9, 10, 11, 0, 1]])
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=re.escape("bad.npz")):
        ReplayMemory.load(bad)


def test_replays_concatenate_with_their_episodes_apart():
    a, b = filled_replay(5), filled_replay(3)
    a.episode[:5], b.episode[:3] = [0, 0, 1, 1, 2], [0, 1, 1]
    both = ReplayMemory.concatenate([a, b])
    assert len(both) == 8
    np.testing.assert_array_equal(both.episode, [0, 0, 1, 1, 2, 3, 4, 4])
    for key in ("height", "primitive", "pixel", "params", "reward"):
        np.testing.assert_array_equal(getattr(both, key), np.concatenate([getattr(a, key)[:5], getattr(b, key)[:3]]))
    with pytest.raises(ValueError, match="shape"):
        ReplayMemory.concatenate([a, ReplayMemory(2, (4, 4))])


# ---------------------------------------------------------------------------------------------- files
def test_policy_save_load_round_trip(tmp_path):
    agent = HybridSAC(small_config(use_bf16=False, seed=7))
    path = tmp_path / "policy.pt"
    save_policy(path, agent, metadata={"env_steps": 123})
    assert not (tmp_path / "policy.pt.tmp").exists()
    loaded = load_policy(path, use_bf16=False)
    assert loaded.metadata == {"env_steps": 123} and loaded.config.seed == 7
    assert state_equal(agent.networks.state_dict(), loaded.networks.state_dict())
    hm = random_heightmap(np.random.default_rng(0), SMALL)
    a, b = agent.act(hm, t=1), loaded.act(hm, t=1)
    assert (a.primitive, a.row, a.col) == (b.primitive, b.row, b.col)
    np.testing.assert_array_equal(a.params, b.params)


def test_load_policy_rejects_other_files(tmp_path):
    cases = {
        "random.bin": lambda p: p.write_bytes(b"\x00garbage" * 10),
        "plain_dict.pt": lambda p: torch.save({"weights": torch.zeros(2)}, p),
        "other_format.pt": lambda p: torch.save({"format": "picking.other", "version": 1}, p),
        "missing_keys.pt": lambda p: torch.save({"format": "picking.hybrid_sac", "version": 1}, p),
        "tensor.pt": lambda p: torch.save(torch.zeros(3), p),
        "training_state.pt": lambda p: save_training_state(p, HybridSAC(small_config())),
    }
    for name, write in cases.items():
        path = tmp_path / name
        write(path)
        with pytest.raises(ValueError, match=re.escape(str(path))):
            load_policy(path)
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "absent.pt")


# ---------------------------------------------------------------------------------------------- learning
@pytest.mark.parametrize("choices", ["paper", "ours"])
def test_smoke_twenty_updates_change_every_network(choices):
    agent = HybridSAC(paper_config() if choices == "paper" else small_config())
    before = {k: v.clone() for k, v in agent.networks.state_dict().items()}
    alpha_before = agent.alpha().clone()
    memory = filled_replay(30)
    for _ in range(20):
        metrics = agent.update(memory.sample(agent.config.batch_size))
    assert all(math.isfinite(v) for v in metrics.values())
    assert metrics["num_updates"] == 20 and agent.num_updates == 20
    for t in range(agent.horizon):
        for p in ("grasp", "shift"):
            for module in ("encoder", "actor", "critic", "state_bridge", "action_bridge"):
                prefix = f"steps.{t}.{p}.{module}."
                changed = [not torch.equal(before[k], v) for k, v in agent.networks.state_dict().items() if k.startswith(prefix)]
                # ours: the last step network's shift critic has the fixed value 0 and is not trained
                frozen = choices == "ours" and t == agent.horizon - 1 and p == "shift"
                assert changed and any(changed) != frozen, prefix
    assert not torch.equal(alpha_before, agent.alpha())


def test_updates_are_deterministic_for_a_seed():
    batches = fixed_batches(4)
    states = []
    for _ in range(2):
        agent = HybridSAC(small_config())
        for batch in batches:
            agent.update(batch)
        states.append(agent.networks.state_dict())
    assert state_equal(*states)
    other = HybridSAC(small_config(seed=4))
    assert not state_equal(states[0], other.networks.state_dict())


def test_resume_equals_uninterrupted_run(tmp_path):
    batches = fixed_batches(20, seed=2)
    straight = HybridSAC(small_config(use_target_network=True))
    for batch in batches:
        straight.update(batch)
    first = HybridSAC(small_config(use_target_network=True))
    for batch in batches[:10]:
        first.update(batch)
    save_training_state(tmp_path / "state.pt", first)
    resumed = load_training_state(tmp_path / "state.pt")  # a fresh learner built from the saved config
    for batch in batches[10:]:
        resumed.update(batch)
    assert resumed.num_updates == 20
    assert state_equal(straight.networks.state_dict(), resumed.networks.state_dict())
    assert state_equal(straight.target_networks.state_dict(), resumed.target_networks.state_dict())
    assert torch.equal(straight.log_alpha, resumed.log_alpha)


def test_train_all_steps_off_trains_only_the_recorded_step():
    agent = HybridSAC(small_config(train_all_steps=False, rotation_augmentation=False))
    batch = fixed_batches(1)[0]
    batch["step"][:] = 0  # every transition from the first step: Phi_1 gets no gradient
    before = {k: v.clone() for k, v in agent.networks.state_dict().items()}
    agent.update(batch)
    after = agent.networks.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before if k.startswith("steps.1."))
    assert not all(torch.equal(before[k], after[k]) for k in before if k.startswith("steps.0."))


# ---------------------------------------------------------------------------------------------- acting
def test_act_respects_masks_and_samples_reproducibly():
    agent = HybridSAC(small_config())
    hm = random_heightmap(np.random.default_rng(0), SMALL)
    masks = np.zeros((2, *SMALL), bool)
    masks[Primitive.SHIFT, 5, 7] = True
    d = agent.act(hm, feasible_masks=masks, t=0)
    assert (d.primitive, d.row, d.col) == (Primitive.SHIFT, 5, 7) and d.params.shape == (5,)
    assert np.isneginf(d.q_maps[Primitive.GRASP]).all()
    d = agent.act(hm, feasible_masks={Primitive.GRASP: masks[1], Primitive.SHIFT: masks[0]}, t=0)
    assert (d.primitive, d.row, d.col) == (Primitive.GRASP, 5, 7) and d.params.shape == (3,)
    d = agent.act(hm, feasible_masks=np.zeros((2, *SMALL), bool))  # nothing feasible: masks ignored
    assert np.isfinite(d.q_value)
    agent.act_generator.manual_seed(11)
    s1 = agent.act(hm, greedy=False)
    agent.act_generator.manual_seed(11)
    s2 = agent.act(hm, greedy=False)
    np.testing.assert_array_equal(s1.params, s2.params)
    assert np.all(np.abs(s1.params) <= 1.0)
    g = agent.act(hm, greedy=True)
    assert (g.primitive, g.row, g.col) == (s1.primitive, s1.row, s1.col)
    assert not np.array_equal(g.params, s1.params)


def test_act_with_precomputed_maps_equals_act_alone():
    # Training computes the maps once for the feasibility masks and hands them to act.
    agent = HybridSAC(small_config())
    hm = random_heightmap(np.random.default_rng(3), SMALL)
    maps = agent.predict_maps(hm, t=0, keep_embedding=True)
    for greedy in (True, False):
        agent.act_generator.manual_seed(5)
        alone = agent.act(hm, t=0, greedy=greedy)
        agent.act_generator.manual_seed(5)
        reused = agent.act(hm, t=0, greedy=greedy, maps=maps)
        assert (alone.primitive, alone.row, alone.col) == (reused.primitive, reused.row, reused.col)
        np.testing.assert_array_equal(alone.params, reused.params)
        assert alone.q_value == reused.q_value


def test_bf16_and_fp32_choose_the_same_action():
    """Both precisions pick the same primitive and pixel where the fp32 decision has a clear margin.

    A freshly initialised network's Q maps are almost flat (margins ~1e-6), so this test uses He-initialised
    weights, whose maps vary strongly with the input like a trained network's, and offers each primitive a
    fixed set of 6 feasible pixels per scene, keeping scenes whose fp32 top-2 margin is clear.
    """
    agent = HybridSAC(HybridSACConfig(seed=0, use_bf16=True))
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for m in agent.networks.modules():
            if isinstance(m, torch.nn.Conv2d):
                m.weight.copy_(torch.randn(m.weight.shape, generator=g) * math.sqrt(2.0 / m.weight[0].numel()))
                m.bias.copy_(torch.randn(m.bias.shape, generator=g) * 0.1)
    rng = np.random.default_rng(0)
    compared = 0
    for _ in range(16):
        if compared == 4:
            break
        hm = random_heightmap(rng)
        masks = np.zeros((2, *HEIGHTMAP_SHAPE), bool)
        for p in range(2):
            masks[p, rng.integers(0, 60, 6), rng.integers(0, 80, 6)] = True
        q32 = agent.predict_maps(hm, t=0, bf16=False)
        top = np.sort(np.concatenate([q32[p]["q"][0].numpy()[masks[int(p)]] for p in q32]))[-2:]
        if top[1] - top[0] < 1.0:  # bf16 error of these maps is ~0.2-0.4 at ~20 spread
            continue
        compared += 1
        d32 = agent.act(hm, masks, t=0, bf16=False)
        d16 = agent.act(hm, masks, t=0, bf16=True)
        assert (d32.primitive, d32.row, d32.col) == (d16.primitive, d16.row, d16.col)
        assert d16.q_value == pytest.approx(d32.q_value, rel=0.05, abs=0.5)
        # He-init heads amplify bf16 rounding; 0.1 is 5 % of the range
        np.testing.assert_allclose(d16.params, d32.params, atol=0.1)
    assert compared >= 3


def test_bf16_inference_copy_equals_autocast_and_follows_weight_changes():
    """The bf16 weight copy (and its fused linear + ReLU) gives autocast's maps bit for bit, and is rebuilt
    after an update or a load, so acting never uses stale weights."""
    agent = HybridSAC(small_config(use_bf16=True))
    hm = random_heightmap(np.random.default_rng(1), SMALL)

    def autocast_maps():
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
            return agent.networks.q_maps(agent._heightmaps(hm), 0)

    def assert_same(expected, got):
        for p in PRIMITIVES:
            for name in ("embedding", "action", "q"):
                assert torch.equal(expected[p][name].float(), got[p][name].float()), (p, name)

    got = agent.predict_maps(hm, t=0, keep_embedding=True)
    assert got[Primitive.GRASP]["embedding"].dtype == torch.bfloat16
    assert_same(autocast_maps(), got)
    copy = agent.inference_networks()
    assert agent.inference_networks() is copy  # cached while the weights stay the same
    agent.update(filled_replay(16, seed=2).sample(4))  # one Adam step: too small to show in bf16 maps
    assert agent.inference_networks() is not copy
    before = agent.predict_maps(hm, t=0)[Primitive.GRASP]["q"].clone()
    with torch.no_grad():
        agent.networks.fcn(0, Primitive.GRASP).critic.layers[-1].bias.add_(1.0)  # in place, like an optimizer
    after = agent.predict_maps(hm, t=0, keep_embedding=True)
    assert torch.allclose(after[Primitive.GRASP]["q"], before + 1.0, atol=0.02)
    assert_same(autocast_maps(), after)
    other = HybridSAC(small_config(use_bf16=True, seed=9))
    agent.networks.load_state_dict(other.networks.state_dict())
    assert_same(autocast_maps(), agent.predict_maps(hm, t=0, keep_embedding=True))
    assert agent.inference_networks(bf16=False) is agent.networks


def test_config_schedule_and_defaults():
    cfg = HybridSACConfig(**PAPER)
    assert (cfg.lr, cfg.alpha_lr, cfg.batch_size, cfg.gamma, cfg.horizon, cfg.alpha_init) == (1e-4, 1e-4, 16, 0.99, 2, 0.01)
    assert HybridSACConfig().alpha_lr == 1e-3  # ours
    # a file from before a field existed loads with the value the code had then
    old = {k: v for k, v in cfg.to_dict().items() if k not in ("action_encoding", "tabu")}
    assert HybridSACConfig.from_dict(old).action_encoding == "normalized"  # the architecture it was trained with
    assert HybridSACConfig.from_dict(old).tabu  # the decision rule's fixes apply to older files too
    assert cfg.target_entropy(Primitive.GRASP) == -3.0 and cfg.target_entropy(Primitive.SHIFT) == -5.0
    assert cfg.epsilon(0) == pytest.approx(0.9) and cfg.epsilon(1000) == pytest.approx(0.55)
    assert cfg.epsilon(2000) == pytest.approx(0.2) and cfg.epsilon(10**6) == pytest.approx(0.2)
    assert HybridSACConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError):
        HybridSACConfig.from_dict({"no_such_field": 1})
    agent = HybridSAC(HybridSACConfig(alpha_init=0.01))
    torch.testing.assert_close(agent.alpha(), torch.full((2, 2), 0.01))
    assert agent.networks.network_index(0) == 0 and agent.networks.network_index(5) == 1


# ------------------------------------------------------------------------------- greedy policy
class RejectRows:
    """A stand-in validator: candidates in rows >= ``row`` are infeasible."""

    def __init__(self, row: int):
        self.row = row

    def batch_feasible(self, primitive, params, heightmap, pixels, half_turn=False):
        return np.asarray(pixels)[:, 0] < self.row

    def check(self, action, heightmap):
        return types.SimpleNamespace(feasible=action.row < self.row, reason="")

    def first_feasible(self, actions, heightmap):  # Validator.first_feasible without a reachability map
        return next((a for a in actions if self.check(a, heightmap).feasible), None)


class HeuristicFits(RejectRows):
    """RejectRows, but the heuristic's actions pass: its wall search finds a pose the networks' searches do not."""

    def check(self, action, heightmap):
        return types.SimpleNamespace(feasible=action.row < self.row or action.source == "heuristic", reason="")


def test_critic_values_match_the_q_map_at_the_actors_parameters():
    agent = HybridSAC(small_config(use_bf16=False))
    hm = random_heightmap(np.random.default_rng(4), SMALL)
    maps = agent.predict_maps(hm, t=0, keep_embedding=True)
    pixels = np.array([[3, 4], [10, 15]])
    for p in PRIMITIVES:
        params = maps[p]["action"][0].numpy()[:, pixels[:, 0], pixels[:, 1]].T
        q = agent.critic_values(maps[p]["embedding"], p, 0, pixels, params)
        np.testing.assert_allclose(q, maps[p]["q"][0].numpy()[pixels[:, 0], pixels[:, 1]], rtol=1e-4, atol=1e-5)


def test_policy_ranks_object_pixels_first_and_searches_parameters(monkeypatch):
    agent = HybridSAC(small_config(use_bf16=False, grasp_success_floor=0.0))  # Phi_0's ranking alone
    policy = HybridSACPolicy(agent, RejectRows(12))
    hm = random_heightmap(np.random.default_rng(5), SMALL)
    mask = np.zeros(SMALL, bool)
    mask[4:8, 10:14] = True
    obs = types.SimpleNamespace(heightmap=hm, mask=mask)

    def critic_values(embedding, primitive, t, pixels, params, bf16=None):  # grasps with yaw pi/8 are best
        if primitive != Primitive.GRASP:
            return np.full(len(params), -10.0)
        yaw = np.array([denormalize(primitive, a)[1] for a in params])
        return -(yaw - math.pi / 8) ** 2

    monkeypatch.setattr(agent, "critic_values", critic_values)
    a = policy.act(obs)
    assert a.primitive == Primitive.GRASP and object_pixels(mask)[a.row, a.col]
    assert denormalize(Primitive.GRASP, a.params)[1] == pytest.approx(math.pi / 8, abs=1e-6)
    # Nothing on the objects is feasible: the best feasible pixel elsewhere.
    policy.reset(0)
    obs.mask = np.zeros(SMALL, bool)
    obs.mask[13:16, 2:5] = True
    a = policy.act(obs)
    assert a.row < 12 and a.primitive == Primitive.GRASP


# ------------------------------------------------------------------------------- ours: the learner's fixes
def test_periodic_yaw_encoding_is_continuous_across_the_wrap_and_half_turn_invariant():
    from picking.policies.hybrid_sac.model import encode_actions

    eps = 1e-3
    for p, values in ((Primitive.GRASP, lambda pitch, yaw, roll: [pitch, yaw, 0.05]),
                      (Primitive.SHIFT, lambda pitch, yaw, roll: [roll, pitch, yaw, 0.05, 0.3])):
        # the same hand pose either side of the +-90 degree wrap: (pitch, yaw) and (-pitch, yaw - pi)
        below = normalize(p, values(0.3, math.pi / 2 - eps, 0.2))
        above = normalize(p, values(-0.3, -math.pi / 2 + eps, -0.2))
        x = torch.tensor(np.stack([below, above]), dtype=torch.float32)
        periodic = encode_actions(p, x, "periodic")
        assert float((periodic[0] - periodic[1]).abs().max()) < 1e-2
        paper = encode_actions(p, x, "normalized")
        assert float((paper[0] - paper[1]).abs().max()) > 1.0  # the paper's code jumps there
        # yaws 90 degrees apart are far apart (the closing axis turned across)
        across = normalize(p, values(0.0, 0.0, 0.0)), normalize(p, values(0.0, -math.pi / 2 + eps, 0.0))
        q = encode_actions(p, torch.tensor(np.stack(across), dtype=torch.float32), "periodic")
        assert float((q[0] - q[1]).abs().max()) > 1.5


def test_bootstrap_at_object_pixels_with_the_prior_correction():
    agent = HybridSAC(small_config(use_bf16=False))
    _constant_last_critic(agent, 0.7, 0.4)
    batch = agent._to_torch(fixed_batches(1)[0])
    batch["next_mask"][:] = False
    batch["next_mask"][0, :, 3, 4] = True  # one object pixel in the first state, none in the others
    prior = 0.25
    q = agent.max_next_q(batch["next_heightmap"], 1, batch["next_mask"], prior)
    # a critic trained on 50/50 batches says 0.7; at a 25 % base rate the odds are a third of that
    odds = 0.7 / 0.3 * prior / (1 - prior)
    assert float(q[0]) == pytest.approx(odds / (1 + odds), rel=1e-5)
    assert torch.equal(q[1:], torch.zeros(3))  # no object pixel: 0
    agent.config.prior_correction = False
    assert float(agent.max_next_q(batch["next_heightmap"], 1, batch["next_mask"], prior)[0]) == pytest.approx(0.7)


def test_per_primitive_balanced_batches():
    memory = filled_replay(200, success_rate=0.3)
    memory.effective[:200] = np.arange(200) % 5 == 0
    idx = memory.sample_indices(16, rng=np.random.default_rng(0), shift_share=0.25)
    shifts = memory.primitive[idx] == int(Primitive.SHIFT)
    assert shifts.sum() == 4 and memory.effective[idx][shifts].sum() == 2
    assert (memory.reward[idx][~shifts] > 0.5).sum() == 6
    assert memory.grasp_success_rate() == pytest.approx(
        float((memory.reward[:200][memory.primitive[:200] == 0] > 0.5).mean()))


class CountingValidator(RejectRows):
    """RejectRows that records which actions went through the exact check."""

    def __init__(self, row: int):
        super().__init__(row)
        self.checked: list = []

    def check(self, action, heightmap):
        self.checked.append((action.primitive, action.row, action.col, np.asarray(action.params).copy()))
        return super().check(action, heightmap)


def test_exploration_samples_only_actions_that_pass_the_checks():
    from picking.policies.hybrid_sac.learner import HybridSACLearner

    rng = np.random.default_rng(6)
    for limit in (12, 3):
        validator = CountingValidator(limit)
        learner = HybridSACLearner(small_config(use_bf16=False), validator, seed=1)
        for _ in range(5):
            mask = np.zeros(SMALL, bool)
            mask[2:14, 3:18] = True
            obs = types.SimpleNamespace(heightmap=random_heightmap(rng, SMALL), mask=mask)
            action = learner.act(obs, env_step=0, episode_step=0, explore=True)
            assert action.row < limit, "a sampled action the checks reject reached the env"
            key = (action.primitive, action.row, action.col)
            assert any(c[:3] == key and np.array_equal(c[3], action.params) for c in validator.checked)


def test_tabu_avoids_a_failed_action_until_the_scene_changes_there(monkeypatch):
    from picking.policies.episode_memory import changed_near

    agent = HybridSAC(small_config(use_bf16=False))
    policy = HybridSACPolicy(agent, RejectRows(99))
    hm = random_heightmap(np.random.default_rng(5), SMALL)
    hm[3] = 0.0
    hm[3, 4:9, 4:9] = 0.04
    hm[3, 10:15, 12:17] = 0.04
    mask = hm[3] > 0.01
    obs = types.SimpleNamespace(heightmap=hm, mask=mask)
    first = policy.act(obs)
    for _ in range(3):  # nothing changed (a failed grasp): never the same neighbourhood again
        again = policy.act(types.SimpleNamespace(heightmap=hm.copy(), mask=mask))
        assert abs(again.row - first.row) + abs(again.col - first.col) > 2 or again.primitive != first.primitive
    # the scene changed only far away (noise, another object): still tabu
    noisy = hm.copy()
    noisy[3] += np.random.default_rng(0).normal(0, 0.002, SMALL).astype(np.float32)
    assert not changed_near(hm[3], noisy[3], first.row, first.col)
    moved = hm.copy()
    moved[3, max(first.row - 2, 0):first.row + 3, max(first.col - 2, 0):first.col + 3] += 0.03
    assert changed_near(hm[3], moved[3], first.row, first.col)


def test_steered_critic_matches_its_map_turns_with_yaw_and_is_continuous_at_the_wrap():
    agent = HybridSAC(small_config(use_bf16=False, steered_critic=True))
    hm = torch.as_tensor(random_heightmap(np.random.default_rng(2), SMALL))[None]
    fcn = agent.networks.fcn(0, Primitive.GRASP)
    with torch.no_grad():
        out = fcn(hm)
        pixels = torch.tensor([[[3, 4], [9, 12]]])
        actions = out["action"][0, :, pixels[0, :, 0], pixels[0, :, 1]].T
        q = fcn.query(out["embedding"], pixels, actions)
        torch.testing.assert_close(q, out["q"][0, 0, pixels[0, :, 0], pixels[0, :, 1]], rtol=1e-4, atol=1e-5)
        # the same hand pose either side of the +-90 degree wrap gives the same value
        eps = 1e-4
        a = torch.tensor(np.stack([normalize(Primitive.GRASP, [0.2, math.pi / 2 - eps, 0.05]),
                                   normalize(Primitive.GRASP, [-0.2, -math.pi / 2 + eps, 0.05])]), dtype=torch.float32)
        q2 = fcn.query(out["embedding"], torch.tensor([[9, 12], [9, 12]]), a)
        assert float((q2[0] - q2[1]).abs()) < 1e-3
    # the actor's gradient sees the yaw through the sampling positions
    yaw = torch.tensor([[0.3, 0.1, 0.0]], requires_grad=True)
    fcn.query(out["embedding"], torch.tensor([[9, 12]]), yaw, detach_params=True, detach_embedding=True).sum().backward()
    assert float(yaw.grad[0, 1].abs()) > 0


def test_critic_search_scores_the_heuristics_candidates(monkeypatch):
    """With heuristic_candidates (ours), poses the heuristic proposes reach the critic: here the only feasible
    candidate is the heuristic's, and it is what the policy chooses."""
    agent = HybridSAC(small_config(use_bf16=False))
    hm = random_heightmap(np.random.default_rng(6), SMALL)
    mask = np.zeros(SMALL, bool)
    mask[4:8, 10:14] = True
    obs = types.SimpleNamespace(heightmap=hm, mask=mask)
    proposal = normalize(Primitive.GRASP, [0.3, 1.0, 0.05])

    class OnlyTheProposal(RejectRows):
        def batch_feasible(self, primitive, params, heightmap, pixels, half_turn=False):
            if primitive != Primitive.GRASP:
                return np.zeros(len(params), bool)
            return np.all(np.isclose(np.asarray(params), proposal), axis=1) & (np.asarray(pixels)[:, 0] == 5)

        def check(self, action, heightmap):
            return types.SimpleNamespace(feasible=bool(np.allclose(action.params, proposal)), reason="")

    policy = HybridSACPolicy(agent, OnlyTheProposal(0))
    assert policy.heuristic is not None
    monkeypatch.setattr(policy.heuristic, "candidates", lambda o, grasp_only=False: [
        (Primitive.GRASP, proposal[None], np.array([[5, 11]]))])
    a = policy.act(obs)
    assert (a.primitive, a.row, a.col, a.source) == (Primitive.GRASP, 5, 11, "heuristic_pose")
    np.testing.assert_allclose(a.params, proposal)
    # The paper's decision has no such candidates: nothing passes its critic search here.
    agent.config.heuristic_candidates = agent.config.heuristic_when_stuck = False
    assert HybridSACPolicy(agent, OnlyTheProposal(0)).heuristic is None


def test_without_actor_proposals_the_critic_search_scores_the_grid_alone():
    """actor_proposals False (ours): the actor's own parameters never reach the critic search, so no decision
    of it is the actor's; with them (the default) the actor's are scored beside the grid."""
    hm = random_heightmap(np.random.default_rng(7), SMALL)
    mask = np.zeros(SMALL, bool)
    mask[4:8, 10:14] = True
    obs = types.SimpleNamespace(heightmap=hm, mask=mask)
    seen = {}

    class Recording(RejectRows):
        def batch_feasible(self, primitive, params, heightmap, pixels, half_turn=False):
            seen.setdefault(primitive, []).append(np.asarray(params).copy())
            return super().batch_feasible(primitive, params, heightmap, pixels)

    for proposals in (True, False):
        seen.clear()
        agent = HybridSAC(small_config(use_bf16=False, heuristic_candidates=False, actor_proposals=proposals))
        policy = HybridSACPolicy(agent, Recording(99))
        sources = {policy.act(obs).source for _ in range(3)}
        grid = len(search_grid(Primitive.GRASP))
        scored = sum(len(a) for a in seen[Primitive.GRASP])
        assert scored % (grid + proposals) == 0  # per pixel: the grid, and the actor's own when proposals
        if not proposals:
            assert sources <= {"grid"}


def test_poses_like_a_failed_action_go_last():
    """failed_pose_memory (ours): a candidate within 3 cm of a failed action with the same closing axis and
    tilt (the hand's half turn included) counts as the same pose; another axis, tilt or place does not."""
    from picking.policies.episode_memory import pose_vectors as _pose_vectors

    policy = HybridSACPolicy(HybridSAC(small_config(use_bf16=False)), RejectRows(99))
    failed = [0.44, 0.55, 0.075]  # pitch, yaw (rad), width: seed 1013's grasp of nothing
    policy.memory.failed = [Action(Primitive.GRASP, 26, 53, normalize(Primitive.GRASP, failed))]
    candidates = {
        "same pose 2 cells away": ([0.43, 0.53, 0.075], (24, 52), True),
        "closing axis 45 deg off": ([0.44, 0.55 + np.pi / 4, 0.075], (26, 53), False),
        "upright": ([0.0, 0.55, 0.075], (26, 53), False),
        "4 cm away": ([0.44, 0.55, 0.075], (26, 61), False),
    }
    params = np.array([normalize(Primitive.GRASP, v) for v, _, _ in candidates.values()])
    where = np.array([w for _, w, _ in candidates.values()])
    got = policy.memory.like_failed(Primitive.GRASP, params, where)
    assert dict(zip(candidates, got)) == {k: v for k, (_, _, v) in candidates.items()}
    # across the yaw wrap: the hand's half turn, (pitch, yaw) -> (-pitch, yaw - pi), is the same pose
    near_wrap = np.array([normalize(Primitive.GRASP, v) for v in ([0.44, 1.56, 0.075], [-0.44, -1.56, 0.06])])
    np.testing.assert_allclose(*_pose_vectors(Primitive.GRASP, near_wrap)[:, :4], atol=0.05)
    policy.memory.failed = [Action(Primitive.GRASP, 26, 53, near_wrap[0])]
    assert policy.memory.like_failed(Primitive.GRASP, near_wrap[1:], np.array([[26, 54]])).all()
    assert not policy.memory.like_failed(Primitive.SHIFT, np.zeros((1, 5)), np.array([[26, 53]])).any()  # grasps only
    # shifts: the same push direction near a failed one
    push = lambda direction: normalize(Primitive.SHIFT, [0.0, 0.0, direction, 0.08, direction])
    policy.memory.failed = [Action(Primitive.SHIFT, 10, 70, push(-1.57))]
    assert policy.memory.like_failed(Primitive.SHIFT, np.array([push(-1.4), push(1.57)]), np.array([[11, 70]] * 2)).tolist() \
        == [True, False]
    policy.memory.failed_poses = False  # the paper's decision remembers nothing
    assert not policy.memory.like_failed(Primitive.SHIFT, np.array([push(-1.4)]), np.array([[11, 70]])).any()


def test_failed_actions_are_remembered_and_their_poses_tried_last(monkeypatch):
    """A grasp the mask shows as failed is remembered. With a critic that values that very pose most, the
    next decision still chooses another pose (the memory); without the memory it chooses the same pose."""
    from picking.policies.episode_memory import pose_vectors as _pose_vectors

    hm = random_heightmap(np.random.default_rng(8), SMALL)
    mask = np.zeros(SMALL, bool)
    mask[4:9, 6:11] = True
    obs = types.SimpleNamespace(heightmap=hm, mask=mask)
    chosen = {}
    for memory in (True, False):
        agent = HybridSAC(small_config(use_bf16=False, failed_pose_memory=memory, heuristic_candidates=False,
                                        grasp_success_floor=0.0))  # the untrained Phi_1 would defer the grasps
        policy = HybridSACPolicy(agent, RejectRows(99))
        first = policy.act(obs)
        assert first.primitive == Primitive.GRASP

        def likes_the_first(embedding, primitive, t, where, params, bf16=None, first=first):
            if primitive != first.primitive:
                return np.full(len(params), -10.0)
            pose = np.linalg.norm(_pose_vectors(primitive, params) - _pose_vectors(primitive, first.params[None]), axis=1)
            return -pose - 0.01 * np.hypot(where[:, 0] - first.row, where[:, 1] - first.col)

        monkeypatch.setattr(agent, "critic_values", likes_the_first)
        second = policy.act(obs)  # the mask did not change: the first grasp failed
        assert policy.memory.failed == [first]
        policy.memory.failed_poses = True
        where = np.array([[second.row, second.col]])
        chosen[memory] = bool(policy.memory.like_failed(second.primitive, second.params[None], where)[0])
    assert chosen == {True: False, False: True}


def floor_critic(success: float, asked: list | None = None):
    """A stand-in for ``HybridSAC.critic_values``: Phi_1 gives every grasp the success probability
    ``success``; Phi_0 values every grasp (10) above every shift (1). ``asked`` collects (primitive, t)."""
    def values(embedding, primitive, t, where, params, bf16=None):
        if asked is not None:
            asked.append((primitive, t))
        if t == 1:
            return np.full(len(params), success)
        return np.full(len(params), 10.0 if primitive == Primitive.GRASP else 1.0)
    return values


def test_grasps_unlikely_to_hold_go_after_the_shifts(monkeypatch):
    """grasp_success_floor (ours): Phi_0 values every grasp above every shift here. When Phi_1 gives the grasps
    a success probability below the floor, the decision shifts, once: the next one grasps; above it, or with
    the floor at 0 (the paper), it grasps. Phi_1 is asked about grasps only."""
    mask = np.zeros(SMALL, bool)
    mask[4:9, 6:11] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(10), SMALL), mask=mask)
    asked = []
    chosen = {}
    for floor, success in ((0.5, 0.1), (0.5, 0.9), (0.0, 0.1)):
        agent = HybridSAC(small_config(use_bf16=False, heuristic_candidates=False, grasp_success_floor=floor,
                                       unlikely_grasps_after="shifts"))
        policy = HybridSACPolicy(agent, RejectRows(99))
        monkeypatch.setattr(agent, "critic_values", floor_critic(success, asked))
        chosen[floor, success] = policy.act(obs).primitive
        if (floor, success) == (0.5, 0.1):  # deferred for one shift: the next decision grasps, then defers again
            assert [policy.act(obs).primitive for _ in range(2)] == [Primitive.GRASP, Primitive.SHIFT]
    assert chosen == {(0.5, 0.1): Primitive.SHIFT, (0.5, 0.9): Primitive.GRASP, (0.0, 0.1): Primitive.GRASP}
    assert {pt for pt in asked if pt[1] == 1} == {(Primitive.GRASP, 1)}
    with pytest.raises(ValueError, match="grasp_success_floor"):
        small_config(grasp_success_floor=1.5)


def test_unlikely_grasps_after_likelier_grasps_only(monkeypatch):
    """unlikely_grasps_after="grasps": the primitive is Phi_0's choice as without the floor (grasps here), and
    among the grasps the likely ones go first whatever Phi_0 says (here: grasps left of column 8)."""
    mask = np.zeros(SMALL, bool)
    mask[4:9, 4:12] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(11), SMALL), mask=mask)

    def values(embedding, primitive, t, where, params, bf16=None):
        if t == 1:
            return np.where(where[:, 1] < 8, 0.9, 0.1)
        return (10.0 + where[:, 1]) if primitive == Primitive.GRASP else np.full(len(params), 1.0)

    agent = HybridSAC(small_config(use_bf16=False, heuristic_candidates=False, grasp_success_floor=0.5,
                                   unlikely_grasps_after="grasps"))
    policy = HybridSACPolicy(agent, RejectRows(99))
    monkeypatch.setattr(agent, "critic_values", values)
    a = policy.act(obs)
    assert a.primitive == Primitive.GRASP and a.col < 8
    # every grasp unlikely: still a grasp (the "shifts" scope would shift here)
    monkeypatch.setattr(agent, "critic_values",
                        lambda e, p, t, w, a, bf16=None: np.full(len(a), 0.1) if t == 1 else values(e, p, t, w, a))
    policy.reset(0)
    assert policy.act(obs).primitive == Primitive.GRASP
    agent.config.unlikely_grasps_after = "shifts"
    policy.reset(0)
    assert policy.act(obs).primitive == Primitive.SHIFT
    with pytest.raises(ValueError, match="unlikely_grasps_after"):
        small_config(unlikely_grasps_after="never")


def test_phi1_ranks_the_grasps_and_phi0_the_primitives(monkeypatch):
    """grasp_ranking (ours): Phi_0 prefers grasps at high columns, Phi_1 (every grasp likely, above the floor)
    those at low columns. "phi1" takes Phi_1's likeliest grasp, "phi0" (the paper) Phi_0's best; Phi_0 still
    chooses the primitive: valued above every grasp, a shift is taken with either ranking."""
    mask = np.zeros(SMALL, bool)
    mask[4:9, 4:12] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(11), SMALL), mask=mask)

    def critic(shift_value):
        def values(embedding, primitive, t, where, params, bf16=None):
            if t == 1:
                return 0.95 - 0.02 * where[:, 1]
            return (10.0 + where[:, 1]) if primitive == Primitive.GRASP else np.full(len(params), shift_value)
        return values

    def decide(ranking, shift_value=1.0):
        agent = HybridSAC(small_config(use_bf16=False, heuristic_candidates=False, grasp_success_floor=0.25,
                                       unlikely_grasps_after="grasps", grasp_ranking=ranking))
        monkeypatch.setattr(agent, "critic_values", critic(shift_value))
        return HybridSACPolicy(agent, RejectRows(99)).act(obs)

    by_phi1, by_phi0 = decide("phi1"), decide("phi0")
    assert by_phi1.primitive == by_phi0.primitive == Primitive.GRASP
    assert by_phi1.col < 6 and by_phi0.col > 9  # the object spans columns 4-11 (the grown mask a little more)
    assert decide("phi1", shift_value=100.0).primitive == decide("phi0", shift_value=100.0).primitive == Primitive.SHIFT
    with pytest.raises(ValueError, match="grasp_ranking"):
        small_config(grasp_ranking="phi2")


def test_near_shifts_move_the_object_an_unlikely_grasp_would_try(monkeypatch):
    """unlikely_grasps_after="near_shifts" (ours): Phi_0 values every grasp above every shift here. When the
    chosen grasp is below the floor, the networks' sampled shift at object pixels near it goes instead, once
    (the next decision grasps); above the floor, the grasp."""
    from picking.policies.hybrid_sac.policy import NEAR_SHIFT_CELLS, preferred_pixels

    mask = np.zeros(SMALL, bool)
    mask[1:15, 1:19] = True  # wider than the neighbourhood
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(10), SMALL), mask=mask)

    def decide_twice(success):
        agent = HybridSAC(small_config(use_bf16=False, heuristic_candidates=False, grasp_success_floor=0.5,
                                       unlikely_grasps_after="near_shifts", heuristic_when_stuck=False))
        policy = HybridSACPolicy(agent, RejectRows(99))
        monkeypatch.setattr(agent, "critic_values", floor_critic(success))
        searched, sampled_where = [], []
        critic_search, sampled_search = policy._critic_search, policy._sampled_search

        def record_search(*args, **kwargs):
            searched.append(critic_search(*args, **kwargs))
            return searched[-1]

        def record_samples(heightmap, t, where, *args, **kwargs):
            sampled_where.append(where)
            return sampled_search(heightmap, t, where, *args, **kwargs)

        monkeypatch.setattr(policy, "_critic_search", record_search)
        monkeypatch.setattr(policy, "_sampled_search", record_samples)
        return policy.act(obs), policy.act(obs), searched, sampled_where, preferred_pixels(agent, obs)

    first, second, _, sampled_where, _ = decide_twice(0.9)
    assert first.primitive == Primitive.GRASP and second.primitive == Primitive.GRASP and not sampled_where
    first, second, searched, sampled_where, preferred = decide_twice(0.1)
    assert (first.primitive, first.source) == (Primitive.SHIFT, "sampled") and "p < 0.5" in first.why
    assert second.primitive == Primitive.GRASP  # one shift at a time
    replaced, near = searched[0][0], sampled_where[0]  # the unlikely grasp the critic search chose, and where
    rows, cols = np.nonzero(near)  # the shift was looked for
    assert replaced.primitive == Primitive.GRASP and near[first.row, first.col]
    assert (np.abs(rows - replaced.row) + np.abs(cols - replaced.col)).max() <= NEAR_SHIFT_CELLS
    assert near.sum() < preferred.sum() and not (near & ~preferred).any()


def test_the_heuristic_decides_when_the_likeliest_grasp_is_unlikely(monkeypatch):
    """unlikely_grasps_after="heuristic": the critic search's choice stands when a grasp above the floor is
    feasible; when the chosen grasp is below it, the heuristic's action replaces it, unless that action fails
    the exact check (rows >= 8 here)."""
    mask = np.zeros(SMALL, bool)
    mask[4:9, 4:12] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(11), SMALL), mask=mask)
    agent = HybridSAC(small_config(use_bf16=False, heuristic_candidates=False, grasp_success_floor=0.5,
                                   unlikely_grasps_after="heuristic"))
    policy = HybridSACPolicy(agent, RejectRows(8))
    chosen = {}
    for success, scripted_row in ((0.9, 5), (0.1, 5), (0.1, 9)):
        scripted = Action(Primitive.SHIFT, scripted_row, 6, np.zeros(5), source="heuristic")
        monkeypatch.setattr(policy.heuristic, "act", lambda obs, step=0, grasp_only=False, a=scripted: a)
        monkeypatch.setattr(agent, "critic_values", floor_critic(success))
        policy.reset(0)
        a = policy.act(obs)
        chosen[success, scripted_row] = (a.primitive, a.source)
        assert ("p < 0.5" in a.why) == (a.source == "heuristic")  # the session says why it handed over
    assert chosen == {(0.9, 5): (Primitive.GRASP, "grid"), (0.1, 5): (Primitive.SHIFT, "heuristic"),
                      (0.1, 9): (Primitive.GRASP, "grid")}


def test_the_heuristic_chooses_when_nothing_on_the_objects_passes(monkeypatch):
    """heuristic_when_stuck (ours): with every candidate on the objects rejected (rows >= 3 here; the object is
    at rows 8-12), the heuristic's searches choose rather than the actor at a feasible bare-floor pixel; only
    with an action that passes the exact check, else the decision is the networks' own."""
    agent = HybridSAC(small_config(use_bf16=False))
    scripted = Action(Primitive.SHIFT, 9, 9, np.zeros(5), source="heuristic")
    mask = np.zeros(SMALL, bool)
    mask[8:13, 8:13] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(9), SMALL), mask=mask)
    policy = HybridSACPolicy(agent, HeuristicFits(3))
    monkeypatch.setattr(policy.heuristic, "act", lambda obs, step=0, grasp_only=False: scripted)
    assert policy.act(obs) is scripted
    policy = HybridSACPolicy(agent, RejectRows(3))  # the heuristic's action is refused too: the networks' answer
    monkeypatch.setattr(policy.heuristic, "act", lambda obs, step=0, grasp_only=False: scripted)
    a = policy.act(obs)
    assert (a.source, a.primitive) == ("actor", Primitive.SHIFT) and 7 <= a.row <= 13 and 7 <= a.col <= 13
    agent.config.heuristic_when_stuck = False  # the networks' sampled search finds nothing on the object either:
    a = HybridSACPolicy(agent, RejectRows(3)).act(obs)  # the actor's shift there, unchecked (the env refuses it)
    assert (a.source, a.primitive) == ("actor", Primitive.SHIFT) and 7 <= a.row <= 13 and 7 <= a.col <= 13
    agent.config.stuck_shifts_first = False  # the primitive the critic values higher there
    a = HybridSACPolicy(agent, RejectRows(3)).act(obs)
    assert a.source == "actor" and 7 <= a.row <= 13 and 7 <= a.col <= 13
    agent.config.stuck_shifts_first = True
    agent.config.search_after_samples = True  # before: the whole map's feasibility search, off the object
    a = HybridSACPolicy(agent, RejectRows(3)).act(obs)
    assert a.source == "actor" and a.row < 3


def test_the_networks_sample_parameters_when_nothing_on_the_objects_passes():
    """stuck_samples (ours): only shifts rolled past 0.6 (normalized) pass here, a pose neither the actor nor the
    grid holds; with no heuristic to hand over to, sampled parameters at the object's pixels, ranked by the
    critic, find one. Without them the decision leaves the object (an infeasible or off-object action)."""
    from picking.policies.hybrid_sac.configuration import DECISION_MODES

    class RolledShiftsOnly(RejectRows):
        def batch_feasible(self, primitive, params, heightmap, pixels, half_turn=False):
            return (primitive == Primitive.SHIFT) & (np.asarray(params)[:, 0] > 0.6)

        def check(self, action, heightmap):
            ok = action.primitive == Primitive.SHIFT and float(action.params[0]) > 0.6
            return types.SimpleNamespace(feasible=ok, reason="")

    mask = np.zeros(SMALL, bool)
    mask[8:13, 8:13] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(9), SMALL), mask=mask)
    # the upright grid: the rolled one (shift_grid_rolls) holds rolls of 30 degrees, 1.0 normalized
    config = small_config(**{"use_bf16": False, **DECISION_MODES["networks"], "shift_grid_rolls": False})
    a = HybridSACPolicy(HybridSAC(config), RolledShiftsOnly(0), seed=3).act(obs)
    assert (a.primitive, a.source) == (Primitive.SHIFT, "sampled") and a.params[0] > 0.6
    assert 7 <= a.row <= 13 and 7 <= a.col <= 13  # on the object (its mask grown by object_margin_cells)
    rolled = HybridSACPolicy(HybridSAC(small_config(**{**config.to_dict(), "shift_grid_rolls": True})),
                             RolledShiftsOnly(0), seed=3).act(obs)
    assert (rolled.source, rolled.primitive) == ("grid", Primitive.SHIFT) and rolled.params[0] > 0.6  # new files
    config.heuristic_when_stuck = True  # shipped: the heuristic only where the sampled search finds nothing
    policy = HybridSACPolicy(HybridSAC(config), RolledShiftsOnly(0), seed=3)
    scripted = Action(Primitive.SHIFT, 9, 9, np.array([0.8, 0.0, 0.0, 0.0, 0.0]), source="heuristic")  # it fits
    policy.handoffs.heuristic.act = lambda obs, step=0, grasp_only=False: scripted
    assert policy.act(obs).source == "sampled"
    config.heuristic_after_samples = False  # before 2026-12-23: the heuristic first
    assert policy.act(obs) is scripted
    config.stuck_samples, config.heuristic_when_stuck = 0, False
    b = HybridSACPolicy(HybridSAC(config), RolledShiftsOnly(0), seed=3).act(obs)
    assert not RolledShiftsOnly(0).check(b, obs.heightmap).feasible


def test_the_stuck_search_leaves_a_grasp_phi1_gives_no_chance(monkeypatch):
    """stuck_grasp_floor (ours; the networks mode: 0.1): only grasps of a yaw neither the grid nor the actor
    holds pass here, and no shift. The sampled search finds one; it runs when Phi_1 gives it at least the
    floor, and below it the decision goes on as if nothing passed (the unchecked action, which the env
    refuses). At 0 (the default) and with grasps only it runs whatever Phi_1 says."""
    from picking.policies.hybrid_sac.configuration import DECISION_MODES, HybridSACConfig

    class OddYawGraspsOnly(RejectRows):
        def batch_feasible(self, primitive, params, heightmap, pixels, half_turn=False):
            return (primitive == Primitive.GRASP) & (np.abs(np.asarray(params)[:, 1] - 0.1) < 0.05)

        def check(self, action, heightmap):
            ok = action.primitive == Primitive.GRASP and abs(float(action.params[1]) - 0.1) < 0.05
            return types.SimpleNamespace(feasible=ok, reason="")

    mask = np.zeros(SMALL, bool)
    mask[8:13, 8:13] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(9), SMALL), mask=mask)
    assert DECISION_MODES["networks"]["stuck_grasp_floor"] == 0.1 and HybridSACConfig().stuck_grasp_floor == 0.0

    def decide(success, floor):
        agent = HybridSAC(small_config(**{"use_bf16": False, **DECISION_MODES["networks"], "stuck_grasp_floor": floor}))
        monkeypatch.setattr(agent, "critic_values", floor_critic(success))
        return HybridSACPolicy(agent, OddYawGraspsOnly(0), seed=3).act(obs)

    likely = decide(0.3, 0.1)
    assert (likely.primitive, likely.source) == (Primitive.GRASP, "sampled")
    assert OddYawGraspsOnly(0).check(likely, obs.heightmap).feasible
    hopeless = decide(0.05, 0.1)
    assert hopeless.source == "actor" and not OddYawGraspsOnly(0).check(hopeless, obs.heightmap).feasible
    assert "p < 0.1 by Phi_1" in hopeless.why and not likely.why  # the session says why nothing ran
    assert decide(0.05, 0.0).source == "sampled"
    agent = HybridSAC(small_config(**{"use_bf16": False, **DECISION_MODES["networks"]}))
    monkeypatch.setattr(agent, "critic_values", floor_critic(0.05))
    policy = HybridSACPolicy(agent, OddYawGraspsOnly(0), seed=3)
    assert policy._hopeless(obs.heightmap, likely, grasp_only=False)
    assert not policy._hopeless(obs.heightmap, likely, grasp_only=True)  # with grasps only, no floor


def test_the_stuck_search_draws_again_before_it_gives_up(monkeypatch):
    """stuck_rounds (ours): nothing on the object passes the critic search (rows >= 3 rejected, the object at
    rows 8-12); a round of the sampled search that finds nothing is followed by another with fresh draws, up
    to stuck_rounds, and only then the unchecked action (which the env refuses, one action lost). With
    heuristic_after_samples the heuristic comes after the last round."""
    mask = np.zeros(SMALL, bool)
    mask[8:13, 8:13] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(9), SMALL), mask=mask)
    found = Action(Primitive.SHIFT, 9, 9, np.zeros(5), source="sampled")

    def decide(rounds, answers, **fields):
        policy = HybridSACPolicy(HybridSAC(small_config(use_bf16=False, stuck_rounds=rounds, **fields)), RejectRows(3))
        calls = []
        monkeypatch.setattr(policy, "_sampled_search", lambda *a, **k: calls.append("sampled") or answers[len(calls) - 1])
        if policy.heuristic is not None:
            monkeypatch.setattr(policy.heuristic, "act", lambda *a, **k: calls.append("heuristic") or found)
        return policy.act(obs), calls

    networks = {"heuristic_when_stuck": False, "stuck_rounds_need_feasible": False}
    assert decide(3, [None, found, None], **networks) == (found, ["sampled", "sampled"])
    left, calls = decide(2, [None, None, found], **networks)
    assert calls == ["sampled", "sampled"] and left.source == "actor" and left.row >= 3
    assert decide(1, [None, found], **networks)[0].source == "actor"  # one round: the files before
    assert decide(2, [None, None], heuristic_when_stuck=True,
                  stuck_rounds_need_feasible=False)[1] == ["sampled", "sampled", "heuristic"]


class BatchPassesExactRejects(RejectRows):
    """A stand-in validator: every candidate passes the batch check, those in rows >= ``row`` fail the exact one."""

    def batch_feasible(self, primitive, params, heightmap, pixels, half_turn=False):
        return np.ones(len(pixels), bool)


def test_a_stuck_round_whose_draws_fit_nowhere_is_the_last(monkeypatch):
    """stuck_rounds_need_feasible (ours): where the batch check passes none of a round's draws (rows >= 3
    rejected, the object at rows 8-12), no further round; where draws pass it but the exact check refuses them,
    every round runs; without the flag every round runs anyway."""
    mask = np.zeros(SMALL, bool)
    mask[8:13, 8:13] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(9), SMALL), mask=mask)

    def rounds(validator, need_feasible):
        policy = HybridSACPolicy(HybridSAC(small_config(use_bf16=False, stuck_rounds=3, heuristic_when_stuck=False,
                                                        stuck_rounds_need_feasible=need_feasible)), validator)
        search, calls = policy._sampled_search, []
        monkeypatch.setattr(policy, "_sampled_search", lambda *a, **k: calls.append(1) or search(*a, **k))
        assert policy.act(obs).source == "actor"  # nothing passed: the unchecked answer
        return len(calls)

    assert rounds(RejectRows(3), True) == 1
    assert rounds(RejectRows(3), False) == 3
    assert rounds(BatchPassesExactRejects(3), True) == 3


def test_the_heuristic_grasp_when_stuck_meets_the_same_floor(monkeypatch):
    """heuristic_grasp_floor (ours; default.pt since 2026-12-24, sixth sitting): nothing on the object passes
    (rows >= 3 rejected, the object at rows 8-12), so the heuristic's wall and corner searches answer, here
    with a grasp. With the flag it runs only if Phi_1 gives it at least stuck_grasp_floor, else the
    unchecked action (the env refuses it); without the flag, or above the floor, the heuristic's grasp."""
    mask = np.zeros(SMALL, bool)
    mask[8:13, 8:13] = True
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(9), SMALL), mask=mask)
    scripted = Action(Primitive.GRASP, 9, 9, np.zeros(3), source="heuristic")

    def decide(success, flag):
        agent = HybridSAC(small_config(use_bf16=False, stuck_grasp_floor=0.1, heuristic_grasp_floor=flag))
        monkeypatch.setattr(agent, "critic_values", floor_critic(success))
        policy = HybridSACPolicy(agent, HeuristicFits(3))
        monkeypatch.setattr(policy.heuristic, "act", lambda obs, step=0, grasp_only=False: scripted)
        return policy.act(obs)

    assert decide(0.3, True) is scripted and decide(0.05, False) is scripted
    left = decide(0.05, True)
    assert left.source == "actor" and left.row >= 3 and "p < 0.1 by Phi_1" in left.why


def test_heuristic_takes_turns_after_failures_seen_in_the_mask(monkeypatch):
    """heuristic_after_failures=2 (ours): two actions that changed nothing in the mask, then the heuristic and
    the policy take turns; a grasp that takes an object out of the mask ends the run of failures."""
    agent = HybridSAC(small_config(use_bf16=False, heuristic_after_failures=2))
    policy = HybridSACPolicy(agent, RejectRows(99))
    scripted = Action(Primitive.GRASP, 1, 1, np.zeros(3), source="heuristic")
    monkeypatch.setattr(policy.heuristic, "act", lambda obs, step=0, grasp_only=False: scripted)
    learned = Action(Primitive.GRASP, 5, 5, np.zeros(3), source="policy")
    monkeypatch.setattr(policy, "_decide", lambda obs, grasp_only: learned)
    hm = random_heightmap(np.random.default_rng(7), SMALL)
    full = np.zeros(SMALL, bool)
    full[2:9, 2:9] = True
    emptier = full.copy()
    emptier[2:9, 2:5] = False  # 21 cells fewer: something was taken out

    def act(mask):
        return policy.act(types.SimpleNamespace(heightmap=hm, mask=mask)).source

    assert [act(full) for _ in range(6)] == ["policy", "policy", "heuristic", "policy", "heuristic", "policy"]
    assert act(emptier) == "policy" and policy.failures_in_a_row == 0  # the heuristic's grasp held
    agent.config.heuristic_after_failures = 0  # the default: never
    assert all(act(emptier) == "policy" for _ in range(4))


def test_heuristic_candidates_cover_every_region_and_primitive():
    from picking.policies.heuristic import HeuristicPolicy

    mask = np.zeros(HEIGHTMAP_SHAPE, bool)
    mask[10:18, 10:14] = True  # a rod-like region
    mask[40:46, 70:76] = True  # a cube-like region near the +y wall
    obs = types.SimpleNamespace(heightmap=np.zeros((4, *HEIGHTMAP_SHAPE), np.float32), mask=mask)
    heuristic = HeuristicPolicy(validator=None, seed=0)
    found = heuristic.candidates(obs)
    assert [p for p, _, _ in found] == [Primitive.GRASP, Primitive.SHIFT] * 2
    for p, params, pixels in found:
        assert params.shape == (len(pixels), ACTION_DIMS[p]) and np.all(np.abs(params) <= 1.0)
        on = mask[pixels[:, 0], pixels[:, 1]]
        assert on.all() if p == Primitive.GRASP else on.mean() > 0.3  # shifts also start in the gap to a wall
        assert p == Primitive.GRASP or len(params) <= 400
    assert all(p == Primitive.GRASP for p, _, _ in heuristic.candidates(obs, grasp_only=True))


# ------------------------------------------------------------- ours: the heads only where a decision looks
@pytest.mark.parametrize("bf16", [False, True])
def test_heads_at_pixels_equal_the_whole_maps_there(bf16):
    """predict_maps(pixels=...) gives the whole maps' numbers bit for bit at those pixels (NaN elsewhere),
    and embeddings=... completes the whole maps from them without the encoder."""
    agent = HybridSAC(small_config(use_bf16=bf16))
    hm = random_heightmap(np.random.default_rng(8), SMALL)
    pixels = np.array([[0, 0], [3, 4], [3, 5], [15, 19], [9, 12]])
    at = np.zeros(SMALL, bool)
    at[pixels[:, 0], pixels[:, 1]] = True
    whole = agent.predict_maps(hm, t=0, keep_embedding=True)
    sparse = agent.predict_maps(hm, t=0, keep_embedding=True, pixels=pixels)
    completed = agent.predict_maps(hm, t=0, embeddings={p: m["embedding"] for p, m in sparse.items()})
    for p in PRIMITIVES:
        assert torch.equal(sparse[p]["embedding"], whole[p]["embedding"])
        for name in ("action", "q", "mean", "log_std"):
            w, s = whole[p][name].numpy(), sparse[p][name].numpy()
            assert s.shape == w.shape and np.array_equal(s[..., at], w[..., at]), (p, name)
            assert np.isnan(s[..., ~at]).all()
            assert torch.equal(completed[p][name], whole[p][name]), (p, name)


def _bin_scene(rng: np.random.Generator, objects: int) -> types.SimpleNamespace:
    """A 60 x 80 bin: floor with sensor noise, ``objects`` rotated boxes (3-10 cells a side) of random colour
    and height, and the mask of what stands above the floor."""
    import cv2

    hm = np.zeros((4, *HEIGHTMAP_SHAPE), np.float32)
    hm[:3] = np.clip(np.array([0.45, 0.4, 0.35])[:, None, None] + rng.normal(0, 0.02, (3, *HEIGHTMAP_SHAPE)), 0, 1)
    hm[3] = rng.normal(0, 0.001, HEIGHTMAP_SHAPE)
    for _ in range(objects):
        box = ((rng.uniform(8, 72), rng.uniform(6, 54)), tuple(rng.uniform(3, 10, 2)), rng.uniform(0, 180))
        region = np.zeros(HEIGHTMAP_SHAPE, np.uint8)
        cv2.fillPoly(region, [np.round(cv2.boxPoints(box)).astype(np.int32)], 1)
        region = region.astype(bool)
        hm[:3, region] = rng.random((3, 1))
        hm[3, region] = rng.uniform(0.015, 0.06)
    return types.SimpleNamespace(heightmap=hm, mask=hm[3] > 0.006)


class PlaceValidator:
    """A deterministic stand-in validator that rejects by place and pose, so the searches skip candidates:
    pixels near the walls or in ``forbidden``, tilts beyond 0.7 (normalized) and the ``refused`` primitives
    in the batch check, pixels with (row + 2 col) % 3 == 0 in the exact check."""

    forbidden: np.ndarray | None = None
    refused: tuple = ()

    def batch_feasible(self, primitive, params, heightmap, pixels, half_turn=False):
        r, c = np.asarray(pixels)[:, 0], np.asarray(pixels)[:, 1]
        ok = (r >= 3) & (r < 57) & (c >= 4) & (c < 76) & (np.abs(np.asarray(params)[:, 0]) < 0.7)
        ok &= primitive not in self.refused
        return ok if self.forbidden is None else ok & ~self.forbidden[r, c]

    def check(self, action, heightmap):
        return types.SimpleNamespace(feasible=(action.row + 2 * action.col) % 3 != 0, reason="")

    def first_feasible(self, actions, heightmap):  # Validator.first_feasible without a reachability map
        return next((a for a in actions if self.check(a, heightmap).feasible), None)


@pytest.mark.parametrize("bf16", [True, False])
def test_sparse_heads_choose_as_the_whole_maps(monkeypatch, bf16):
    """Golden test of the heads at the preferred pixels only (the default): the shipped policy chooses exactly
    what it chooses with whole maps (``full_maps``: primitive, pixel, parameters, Q), on fixed bins in every
    branch: the critic search among the object pixels (and again with the first choice tabu), a shift where
    no grasp passes, its ranking past them (an object too small for SEARCH_PIXELS spaced pixels), no objects,
    grasp-only, objects off, and the fallback to the feasibility masks or to the actor's action unchecked
    (nothing near the objects feasible).
    One encoder pass per primitive and decision either way, none on a second decision of the same heightmap
    (``SceneNetworks``). In bf16 (where the CPU has it) and fp32."""
    from picking.policies import DEFAULT_POLICY
    from picking.policies.hybrid_sac.model import FCN, HybridPolicyNetworks

    agent = load_policy(DEFAULT_POLICY, use_bf16=bf16)
    assert agent.config.critic_search and agent.config.act_on_objects
    validator = PlaceValidator()
    sparse, whole = HybridSACPolicy(agent, validator), HybridSACPolicy(agent, validator, full_maps=True)
    rng = np.random.default_rng(17)
    tiny = _bin_scene(rng, 0)
    tiny.heightmap[3, 30:32, 40:42] = 0.03
    tiny.mask = tiny.heightmap[3] > 0.006
    crowded = _bin_scene(rng, 5)
    # (scene, grasp_only, validator's forbidden pixels and refused primitives, act_on_objects, how the
    # sparse policy's networks ran)
    cases = [(_bin_scene(rng, n), False, None, (), True, "sparse") for n in (1, 2, 4, 7)]
    cases += [(crowded, False, None, (Primitive.GRASP,), True, "sparse"), (tiny, False, None, (), True, "sparse, whole"),
              (_bin_scene(rng, 0), False, None, (), True, "whole"), (crowded, True, None, (), True, "sparse"),
              (crowded, False, None, (), False, "whole"),
              (crowded, False, object_pixels(crowded.mask, 3), (), True, "sparse, whole"),
              (crowded, False, object_pixels(crowded.mask, 3), (), True, "sparse")]
    runs, embeds = [], []
    predict_maps, embed, embeddings = agent.predict_maps, FCN.embed, HybridPolicyNetworks.embeddings

    def spy_predict(*args, **kwargs):
        runs.append("sparse" if kwargs.get("pixels") is not None else "whole")
        return predict_maps(*args, **kwargs)

    def spy_embed(self, heightmap):
        embeds.append(1)
        return embed(self, heightmap)

    def spy_embeddings(self, heightmap, t, primitives=PRIMITIVES):  # the encoders, in one stacked pass
        before = len(embeds)
        out = embeddings(self, heightmap, t, primitives)
        if len(embeds) == before:
            embeds.extend([1] * len(out))
        return out

    success_embeds = []  # the grasp encoder of Phi_1 for grasp_success_floor, at most once per decision
    agent_embedding = agent.embedding

    def spy_embedding(*args, **kwargs):
        success_embeds.append(1)
        return agent_embedding(*args, **kwargs)

    monkeypatch.setattr(agent, "predict_maps", spy_predict)
    monkeypatch.setattr(agent, "embedding", spy_embedding)
    monkeypatch.setattr(FCN, "embed", spy_embed)
    monkeypatch.setattr(HybridPolicyNetworks, "embeddings", spy_embeddings)
    for k, (obs, grasp_only, forbidden, refused, on_objects, expected) in enumerate(cases):
        validator.forbidden, validator.refused = forbidden, refused
        agent.config.act_on_objects = on_objects
        # the last two cases are the fallback branch, which runs without heuristic_when_stuck (that rule hands
        # the decision to the heuristic there; test_the_heuristic_chooses_when_nothing_on_the_objects_passes):
        # the feasibility masks over the whole map (search_after_samples), then the actor's action unchecked
        agent.config.heuristic_when_stuck = k < len(cases) - 2
        agent.config.search_after_samples = k == len(cases) - 2
        for policy in (sparse, whole):
            policy.reset(k)
        for again in (False, True):  # the second decision with the first one's neighbourhood tabu
            a = whole.act(obs, grasp_only=grasp_only)
            runs.clear()
            embeds.clear()
            success_embeds.clear()
            b = sparse.act(obs, grasp_only=grasp_only)
            if again:  # the same heightmap (a refused action): no encoder runs, heads only where none ran yet
                assert not embeds and not success_embeds, k
                assert set(runs) <= set(expected.split(", ")) and "sparse" not in runs, k
            else:
                assert ", ".join(runs) == expected, k
                assert len(embeds) - len(success_embeds) == 2, k  # both primitives' encoders, once
                assert len(success_embeds) <= (0 if grasp_only else 1), k
            assert (b.primitive, b.row, b.col, b.q_value, b.source) == (a.primitive, a.row, a.col, a.q_value, a.source), k
            np.testing.assert_array_equal(b.params, a.params)
            for p, q in sparse.last_q_maps.items():  # NaN only where the heads did not run
                ran = ~np.isnan(q)
                assert np.array_equal(q[ran], whole.last_q_maps[p][ran]), k
                assert expected != "sparse" or np.array_equal(ran, object_pixels(obs.mask)), k


def test_a_decision_on_the_same_heightmap_chooses_as_with_the_networks_run_again(monkeypatch):
    """``SceneNetworks``: decisions on an unchanged heightmap (the env refused the last action) keep the
    networks' outputs, and choose exactly what they choose when the networks run again each time; one
    changed height value runs them anew."""
    from picking.policies import DEFAULT_POLICY

    agent = load_policy(DEFAULT_POLICY, use_bf16=False)
    validator = PlaceValidator()
    kept, rerun = HybridSACPolicy(agent, validator), HybridSACPolicy(agent, validator)
    rng = np.random.default_rng(23)
    for k, obs in enumerate([_bin_scene(rng, n) for n in (1, 3, 6)]):
        validator.forbidden = object_pixels(obs.mask, 2) if k == 2 else None  # k == 2: the stuck search
        kept.reset(k), rerun.reset(k)
        for _ in range(3):
            rerun.networks.clear()
            a, b = kept.act(obs), rerun.act(obs)
            assert (a.primitive, a.row, a.col, a.q_value, a.source) == (b.primitive, b.row, b.col, b.q_value, b.source), k
            np.testing.assert_array_equal(a.params, b.params)
    networks = kept.networks
    first = networks.maps(obs.heightmap, 0)
    assert networks.maps(obs.heightmap.copy(), 0) is first
    moved = obs.heightmap.copy()
    moved[3, 10, 10] += 1e-6
    again = networks.maps(moved, 0)
    assert again is not first and networks.maps(obs.heightmap, 0) is not first
    fresh = agent.predict_maps(obs.heightmap, t=0)
    for p in fresh:
        for name in ("q", "action"):
            assert torch.equal(first[p][name], fresh[p][name])


def test_exploration_with_sparse_heads_samples_as_the_whole_maps():
    """The learner's exploration runs the heads at the object pixels when they hold the feasibility check's
    candidates, and samples exactly what it samples with whole maps."""
    from picking.policies.hybrid_sac.learner import HybridSACLearner

    learners = [HybridSACLearner(small_config(use_bf16=False), CountingValidator(9), seed=1) for _ in range(2)]
    learners[1].policy.full_maps = True
    rng = np.random.default_rng(6)
    for _ in range(4):
        mask = np.zeros(SMALL, bool)
        mask[2:14, 3:18] = True
        obs = types.SimpleNamespace(heightmap=random_heightmap(rng, SMALL), mask=mask)
        a, b = (learner.act(obs, env_step=0, episode_step=0, explore=True) for learner in learners)
        assert (a.primitive, a.row, a.col) == (b.primitive, b.row, b.col)
        np.testing.assert_array_equal(a.params, b.params)
    assert np.isnan(learners[0].last_q_maps[Primitive.GRASP]).any()
    assert not np.isnan(learners[1].last_q_maps[Primitive.GRASP]).any()


def _actor_distance(agent, t: int, primitive, batch: dict, target: np.ndarray) -> float:
    """Mean squared distance, in the periodic code, of step network t's actor mean at the batch's stored
    pixels from ``target`` (the behaviour-cloning tests)."""
    fcn = agent.networks.fcn(t, primitive)
    with torch.no_grad():
        x = agent._heightmaps(batch["heightmap"])
        mean, _ = fcn.actor_points(FCN.gather(fcn.embed(x), torch.as_tensor(batch["pixel"])))
    ours = encode_actions(primitive, torch.tanh(mean), "periodic")
    theirs = encode_actions(primitive, torch.as_tensor(np.tile(target, (len(mean), 1)), dtype=torch.float32),
                            "periodic")
    return float(((ours - theirs) ** 2).sum(-1).mean())


def test_behaviour_cloning_pulls_the_grasp_actor_toward_the_heuristics_successes():
    """bc_weight (ours, off by default): the grasp actor's mean at the stored pixel of the heuristic's
    successful grasps moves toward the stored parameters (in the periodic code), and the weight decays to
    0 over bc_updates; failed or the policy's own grasps, and shifts, are not cloned."""
    rng = np.random.default_rng(5)
    memory = ReplayMemory(capacity=8, heightmap_shape=SMALL, seed=0)
    target = np.array([0.5, -0.6, 0.4])  # pitch, yaw, width (normalized)
    for _ in range(8):
        memory.add(random_heightmap(rng, SMALL), Primitive.GRASP, (5, 6), target, 1.0, random_heightmap(rng, SMALL),
                   True, 0, demo=True)
    batch = memory.sample(4, balanced=False)
    config = dict(use_bf16=False, rotation_augmentation=False)

    def distance(agent):
        return _actor_distance(agent, 1, Primitive.GRASP, batch, target)

    cloned, plain = HybridSAC(small_config(bc_weight=5.0, **config)), HybridSAC(small_config(**config))
    start = distance(cloned)
    assert start == pytest.approx(distance(plain))  # the same seed, the same initial actor
    for _ in range(20):
        metrics = cloned.update(batch)
        assert "bc_loss/t1/grasp" in metrics and "bc_loss/t0/shift" not in metrics
        assert "bc_loss/t1/grasp" not in plain.update(batch)
    assert distance(cloned) < 0.5 * start and distance(cloned) < 0.5 * distance(plain)
    decaying = HybridSAC(small_config(bc_weight=5.0, bc_updates=3, **config))
    assert ["bc_loss/t1/grasp" in decaying.update(batch) for _ in range(4)] == [True, True, True, False]
    not_demo = {**batch, "demo": np.zeros(4, bool)}
    assert "bc_loss/t1/grasp" not in HybridSAC(small_config(bc_weight=5.0, **config)).update(not_demo)
    failed = {**batch, "reward": np.zeros(4, np.float32)}
    assert "bc_loss/t1/grasp" not in HybridSAC(small_config(bc_weight=5.0, **config)).update(failed)


def test_behaviour_cloning_of_shifts_pulls_the_shift_actor_toward_the_heuristics_effective_shifts():
    """bc_shifts (ours, off by default): with bc_weight, the shift actor's mean at the stored pixel of the
    heuristic's shifts that moved the objects moves toward the stored parameters; shifts that moved nothing
    are not cloned, and without bc_shifts no shift is."""
    rng = np.random.default_rng(6)
    memory = ReplayMemory(capacity=8, heightmap_shape=SMALL, seed=0)
    target = np.array([0.3, -0.4, 0.5, 0.6, -0.2])  # roll, pitch, yaw, distance, direction (normalized)
    for _ in range(8):
        memory.add(random_heightmap(rng, SMALL), Primitive.SHIFT, (5, 6), target, 0.0, random_heightmap(rng, SMALL),
                   True, 0, effective=True, demo=True)
    batch = memory.sample(4, balanced=False)
    config = dict(use_bf16=False, rotation_augmentation=False, bc_weight=5.0)

    def distance(agent):
        return _actor_distance(agent, 0, Primitive.SHIFT, batch, target)

    cloned, plain = HybridSAC(small_config(bc_shifts=True, **config)), HybridSAC(small_config(**config))
    start = distance(cloned)
    assert start == pytest.approx(distance(plain))
    for _ in range(40):
        assert "bc_loss/t0/shift" in cloned.update(batch)
        assert "bc_loss/t0/shift" not in plain.update(batch)
    assert distance(cloned) < 0.5 * start and distance(cloned) < 0.5 * distance(plain)
    moved_nothing = {**batch, "effective": np.zeros(4, bool)}
    assert "bc_loss/t0/shift" not in HybridSAC(small_config(bc_shifts=True, **config)).update(moved_nothing)


@pytest.mark.parametrize("bf16", [True, False])
def test_stacked_encoders_embed_as_each_primitives_own(bf16):
    """Without autograd both primitives' encoders run as one stacked, grouped encoder (prepacked oneDNN
    weights in bf16), with the orientation channels computed once: the same embeddings bit for bit as each
    FCN's own pass, and rebuilt after an update changes the weights."""
    agent = HybridSAC(HybridSACConfig(use_bf16=bf16))
    rng = np.random.default_rng(3)
    x = agent._heightmaps(np.stack([random_heightmap(rng) for _ in range(2)]))
    for _ in range(2):
        networks = agent.inference_networks()
        with torch.no_grad():
            stacked = networks.embeddings(x, 0)
            for p in PRIMITIVES:
                own = networks.fcn(0, p).embed(x)
                assert torch.equal(stacked[p], own), p
                assert stacked[p].is_contiguous(memory_format=torch.channels_last)
                assert torch.equal(networks.embeddings(x, 0, (p,))[p], own), p  # one encoder alone
                assert torch.equal(agent.embedding(x, p, 0), own), p
        with torch.no_grad():  # an optimizer step writes the weights in place
            for q in agent.networks.fcn(0, Primitive.SHIFT).encoder.parameters():
                q.add_(0.01)


def test_networks_decisions_take_nothing_from_the_heuristic(monkeypatch):
    """--decisions networks: no handoff (stuck, unlikely grasp, failures in a row) and no heuristic pose, in the
    very situations where the shipped rules hand over; every action is the actor's or the grid's."""
    from picking.policies.hybrid_sac.configuration import DECISION_MODES
    from picking.primitives import FROM_HEURISTIC

    shipped = small_config(use_bf16=False, heuristic_after_failures=2)
    networks = small_config(**{"use_bf16": False, "heuristic_after_failures": 2, **DECISION_MODES["networks"]})
    mask = np.zeros(SMALL, bool)
    mask[8:13, 8:13] = True  # the object is below row 3: nothing on it passes RejectRows(3) (stuck)
    obs = types.SimpleNamespace(heightmap=random_heightmap(np.random.default_rng(9), SMALL), mask=mask)
    sources = {}
    for name, config in (("shipped", shipped), ("networks", networks)):
        policy = HybridSACPolicy(HybridSAC(config), RejectRows(3))
        if policy.heuristic is not None:
            scripted = Action(Primitive.SHIFT, 1, 1, np.zeros(5), source="heuristic")
            monkeypatch.setattr(policy.heuristic, "act", lambda o, step=0, grasp_only=False, s=scripted: s)
        sources[name] = {policy.act(obs).source for _ in range(5)}  # the mask never changes: failures in a row
    assert "heuristic" in sources["shipped"]
    assert sources["networks"] and not sources["networks"] & set(FROM_HEURISTIC)
    assert HybridSACPolicy(HybridSAC(networks), RejectRows(3)).heuristic is None


def test_decision_overrides_are_checked_against_the_decision_fields():
    """--set policy.FIELD=VALUE: only decision fields, of their type and range, one line naming the file."""
    from picking.policies import registry
    from picking.typed_yaml import ConfigError

    hybrid = registry.get("hybrid_sac")
    assert registry.decision_overrides(hybrid, "networks", {"tabu": False}, "f.pt")["tabu"] is False
    assert registry.decision_overrides(hybrid, "paper", None, "f.pt")["critic_search"] is False
    for mode, overrides, says in (("shipped", {"lr": 1.0}, "policy.lr is not a decision field"),
                                  ("shipped", {"grasp_success_floor": 2.0}, "policy.grasp_success_floor': 2.0 is out of range"),
                                  ("shipped", {"tabu": "maybe"}, "policy.tabu"),
                                  ("greedy", None, "choose one of shipped, networks, paper")):
        with pytest.raises(ConfigError, match=re.escape(says)) as e:
            registry.decision_overrides(hybrid, mode, overrides, "f.pt")
        assert str(e.value).startswith("f.pt: ") and "\n" not in str(e.value)


def test_stuck_draws_come_from_the_actor_gaussian_at_each_pixel():
    from picking.policies.hybrid_sac.search import actor_draws

    rng = np.random.default_rng(0)
    mean = torch.zeros(1, 3, 4, 5)
    mean[0, :, 2, 3] = torch.tensor([0.5, -1.0, 2.0])
    maps = {"mean": mean, "log_std": torch.full((1, 3, 4, 5), -12.0)}  # std ~6e-6: the draw is tanh(mean)
    where = np.array([[2, 3], [0, 0], [2, 3], [1, 1]])
    uniform = rng.uniform(-1, 1, size=(4, 3))
    drawn = actor_draws(maps, where, uniform, rng, "actor")
    assert np.allclose(drawn[0], np.tanh([0.5, -1.0, 2.0]), atol=1e-4) and np.allclose(drawn[1], 0.0, atol=1e-4)
    mixed = actor_draws(maps, where, uniform, rng, "mixed")  # the first half from the actor, the rest as drawn
    assert np.allclose(mixed[:2], drawn[:2], atol=1e-4) and np.array_equal(mixed[2:], uniform[2:])
    wide = actor_draws({**maps, "log_std": torch.zeros(1, 3, 4, 5)}, where, uniform, rng, "actor")
    assert np.abs(wide).max() < 1.0 and not np.allclose(wide[0], np.tanh([0.5, -1.0, 2.0]), atol=1e-2)


@pytest.mark.parametrize("primitive", [Primitive.GRASP, Primitive.SHIFT])
def test_leaning_draws_near_a_wall_hold_the_hand_along_it_and_tilted_away(primitive):
    """``stuck_draws: leaning``: in the second half, a draw beside a wall has the closing axis (tool y) along
    the wall and the hand leaning (up its tool axis) into the bin; a shift pushes away from the wall. The
    first half, and draws in the middle of the bin, stay as drawn."""
    from picking import action_space as A
    from picking.policies.hybrid_sac.search import LEAN_YAW_SPREAD, leaning_draws
    from picking.validation_geometry import rotations

    rng = np.random.default_rng(3)
    walls = {(1, 40): (1.0, 0.0), (58, 40): (-1.0, 0.0), (30, 2): (0.0, 1.0), (30, 77): (0.0, -1.0)}
    where = np.array([pixel for pixel in walls for _ in range(50)] + [(30, 40)] * 50)
    where = np.vstack([where, where])  # the same pixels in both halves
    uniform = rng.uniform(-1, 1, size=(len(where), ACTION_DIMS[primitive]))
    drawn = leaning_draws(primitive, where, uniform, rng)
    half = len(where) // 2
    assert np.array_equal(drawn[:half], uniform[:half]) and np.array_equal(drawn[-50:], uniform[-50:])
    assert np.abs(drawn).max() <= 1.0
    values = A.denormalize(primitive, drawn[half:-50])
    names = [q.name for q in A.PARAMETERS[primitive]]
    # without the shift's roll (drawn uniformly, it turns the hand about its tool x as well)
    R = rotations(np.zeros(len(values)), values[:, names.index("pitch")], values[:, names.index("yaw")])
    normal = np.array([walls[tuple(p)] for p in where[half:-50]])
    up_the_tool = -R[:, :2, 2]  # where the hand leans, horizontally
    assert (np.sum(up_the_tool * normal, 1) > 0.1).all()
    if primitive == Primitive.GRASP:  # a shift's roll turns its tool y; the grasp's is the closing axis
        closing = R[:, :2, 1] / np.linalg.norm(R[:, :2, 1], axis=1, keepdims=True)
        assert (np.abs(np.sum(closing * normal, 1)) <= np.sin(LEAN_YAW_SPREAD) + 1e-9).all()
    else:
        direction = values[:, names.index("direction")]
        push = np.stack([np.cos(direction), np.sin(direction)], 1)
        assert (np.sum(push * normal, 1) >= 0.5 - 1e-9).all()


def test_the_rolled_shift_grid_adds_rolls_and_keeps_the_upright_grid():
    from picking import action_space as A

    upright, rolled = search_grid(Primitive.SHIFT), search_grid(Primitive.SHIFT, shift_rolls=True)
    assert len(upright) == 160 and len(rolled) == 160 + 8 * 2 * 2 * 4
    rolls = np.degrees(np.abs([A.denormalize(Primitive.SHIFT, r)[0] for r in rolled]))
    assert np.allclose(np.degrees([A.denormalize(Primitive.SHIFT, r)[0] for r in upright]), 0.0)
    assert {round(x) for x in rolls} == {0, 15, 30}
    assert {tuple(r) for r in upright} <= {tuple(r) for r in rolled}  # the upright grid stays in it
    assert len(search_grid(Primitive.GRASP, shift_rolls=True)) == len(search_grid(Primitive.GRASP))


def test_files_saved_before_the_rolled_shift_grid_keep_the_upright_one():
    from picking.policies.hybrid_sac.configuration import HybridSACConfig

    old = HybridSACConfig().to_dict()
    old.pop("shift_grid_rolls")
    assert HybridSACConfig.from_dict(old).shift_grid_rolls is False  # the cells measured on them stand
    assert HybridSACConfig().shift_grid_rolls is True  # new files
