"""The Berscheid et al. baseline: shapes, the discrete action mapping, the shift reward, updates, state and
policy files."""

from __future__ import annotations

import io
import math
import re
import sys
import types

import numpy as np
import pytest
import torch

from picking import action_space as A
from picking.action_space import Primitive
from picking.policies.berscheid import (
    POLICY_FORMAT,
    BerscheidConfig,
    BerscheidLearner,
    BerscheidPolicy,
    DiscreteActions,
    load_berscheid_policy,
)
from picking.primitives import Action

H, W = A.HEIGHTMAP_SHAPE


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """Small convolutions on a shared 2-core machine run far faster on one thread than on two."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def small_config(**kw) -> BerscheidConfig:
    """A tiny, fp32 network so the tests stay fast on any CPU."""
    base = dict(channels=(8, 8, 16), batch_size=4, min_grasps=4, min_shifts=2, use_bf16=False)
    return BerscheidConfig(**{**base, **kw})


class FakeObs:
    def __init__(self, heightmap, mask=None):
        self.heightmap = heightmap.astype(np.float32)
        self.mask = np.zeros((H, W), bool) if mask is None else mask


def random_obs(rng) -> FakeObs:
    hm = np.zeros((4, H, W), np.float32)
    hm[:3] = rng.uniform(0, 1, (3, H, W))
    hm[3] = 0.01
    r, c = rng.integers(5, H - 10), rng.integers(5, W - 10)
    hm[3, r:r + 8, c:c + 8] = 0.05
    mask = hm[3] > 0.02
    return FakeObs(hm, mask)


class RejectRows:
    """A stand-in validator: candidates in rows >= ``row`` are infeasible."""

    def __init__(self, row: int):
        self.row = row
        self.calls = 0

    def batch_feasible(self, primitive, params, heightmap, pixels):
        self.calls += 1
        return np.asarray(pixels)[:, 0] < self.row

    def check(self, action, heightmap):
        return types.SimpleNamespace(feasible=action.row < self.row)

    def first_feasible(self, actions, heightmap):  # Validator.first_feasible without a reachability map
        return next((a for a in actions if self.check(a, heightmap).feasible), None)

    def reachable_actions(self, actions, heightmap):  # no reachability map: every action may be reachable
        return np.ones(len(actions), bool)


class ExactRejectsRows(RejectRows):
    """The batch check passes everything; the exact check rejects rows >= ``row`` (the arm, which the batch
    check does not see), and counts its calls."""

    def batch_feasible(self, primitive, params, heightmap, pixels):
        self.calls += 1
        return np.ones(len(pixels), bool)

    def check(self, action, heightmap):
        self.exact = getattr(self, "exact", 0) + 1
        return super().check(action, heightmap)


# ---------------------------------------------------------------------- shapes
def test_network_and_map_shapes():
    cfg = small_config()
    learner = BerscheidLearner(cfg, None, seed=0)
    x = torch.rand(2, 4, H, W)
    assert learner.networks.grasp(x).shape == (2, 16 * 3, H, W)
    assert learner.networks.shift(x).shape == (2, 8, H, W)
    p = learner.networks.grasp_probability(x)
    v = learner.networks.shift_value(x)
    assert float(p.detach().min()) >= 0 and float(p.detach().max()) <= 1 and float(v.detach().abs().max()) <= 1
    obs = random_obs(np.random.default_rng(0))
    action = learner.act(obs, env_step=0, episode_step=0, explore=False)
    assert isinstance(action, Action) and 0 <= action.row < H and 0 <= action.col < W
    assert action.params.shape == (A.ACTION_DIMS[action.primitive],)
    assert set(learner.last_q_maps) == {Primitive.GRASP, Primitive.SHIFT}
    assert all(m.shape == (H, W) for m in learner.last_q_maps.values())
    # greedy = the argmax of the score maps when everything is feasible
    scores = learner.score_maps(obs.heightmap)
    if action.primitive == Primitive.GRASP:
        assert action.q_value == pytest.approx(float(scores[Primitive.GRASP].max()))


def test_bf16_channels_last_forward_runs():
    learner = BerscheidLearner(small_config(use_bf16=True, channels_last=True), None, seed=0)
    maps = learner.score_maps(np.random.default_rng(0).uniform(0, 0.1, (4, H, W)).astype(np.float32))
    assert maps[Primitive.GRASP].shape == (48, H, W) and maps[Primitive.GRASP].dtype == np.float32


# ---------------------------------------------------------------------- action mapping
def test_grasp_class_mapping_round_trip():
    cfg = BerscheidConfig()
    acts = DiscreteActions(cfg)
    assert len(acts.params[Primitive.GRASP]) == 48
    for k in range(cfg.grasp_classes):
        yaw, width = acts.grasp_values(k)
        assert -math.pi / 2 - 1e-9 <= yaw < math.pi / 2
        assert yaw == pytest.approx(-math.pi / 2 + (k // 3) * math.pi / 16)
        assert width == pytest.approx((0.04, 0.06, 0.08)[k % 3])
        params = acts.to_params(Primitive.GRASP, k)
        pitch, yaw2, width2 = A.denormalize(Primitive.GRASP, params)
        assert pitch == pytest.approx(0.0, abs=1e-12)  # top-down
        assert yaw2 == pytest.approx(yaw) and width2 == pytest.approx(width)
        assert acts.class_of(Primitive.GRASP, params) == k
    # foreign parameters go to the nearest class; +90 deg is the same hand pose as -90 deg
    assert acts.grasp_class(math.radians(89.0), 0.079) == acts.grasp_class(-math.pi / 2, 0.08) == 2
    assert acts.grasp_class(math.radians(12.0), 0.045) == 9 * 3 + 0
    assert acts.class_of(Primitive.GRASP, A.normalize(Primitive.GRASP, [0.5, math.radians(12.0), 0.045])) == 27


def test_shift_class_mapping_round_trip():
    cfg = BerscheidConfig()
    acts = DiscreteActions(cfg)
    for k in range(8):
        params = acts.to_params(Primitive.SHIFT, k)
        roll, pitch, yaw, distance, direction = A.denormalize(Primitive.SHIFT, params)
        assert direction == pytest.approx(-math.pi + k * math.pi / 4)
        assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.0, abs=1e-12)
        assert distance == pytest.approx(0.03)
        assert yaw == pytest.approx(A.wrap_yaw(direction)[0])
        assert acts.class_of(Primitive.SHIFT, params) == k
    assert acts.shift_class(math.pi - 0.01) == 0  # wraps around to -180 deg
    assert acts.shift_class(math.radians(50)) == 5


def test_mirror_tables_are_permutations():
    acts = DiscreteActions(BerscheidConfig())
    for p in (Primitive.GRASP, Primitive.SHIFT):
        n = 48 if p == Primitive.GRASP else 8
        for fr in (False, True):
            for fc in (False, True):
                t = acts.transform_classes(p, fr, fc)
                assert sorted(t.tolist()) == list(range(n))
                assert np.array_equal(t[t], np.arange(n))  # a mirror twice is the identity
    # half turn: the symmetric hand's yaw class is unchanged, a push direction turns by 180 deg
    assert np.array_equal(acts.transform_classes(Primitive.GRASP, True, True), np.arange(48))
    assert np.array_equal(acts.transform_classes(Primitive.SHIFT, True, True), (np.arange(8) + 4) % 8)
    # mirroring x: a push towards +x (class 4) turns towards -x (class 0); +y (class 6) stays
    t = acts.transform_classes(Primitive.SHIFT, True, False)
    assert t[4] == 0 and t[6] == 6


# ---------------------------------------------------------------------- shift reward
def test_shift_reward_hand_made(monkeypatch):
    learner = BerscheidLearner(small_config(shift_window=6), None, seed=0)
    before = np.zeros((48, H, W), np.float32)
    after = np.zeros((48, H, W), np.float32)
    before[5, 20, 20] = 0.3  # inside the window around (22, 22)
    before[7, 50, 70] = 0.95  # far away: ignored
    after[11, 26, 28] = 0.9  # +6 rows, +6 cols: on the window's corner
    after[3, 22, 29] = 0.99  # +7 cols: just outside
    monkeypatch.setattr(learner, "grasp_maps", lambda hms: np.stack([before, after]))
    hm = np.zeros((4, H, W), np.float32)
    assert learner.shift_reward(hm, hm, 22, 22) == pytest.approx(0.6)
    # the reverse change is negative; clipped to [-1, 1]
    monkeypatch.setattr(learner, "grasp_maps", lambda hms: np.stack([after, before]))
    assert learner.shift_reward(hm, hm, 22, 22) == pytest.approx(-0.6)

    # feasible-only max: a validator rejecting rows >= 24 hides the 0.9 at row 26
    learner.validator = RejectRows(24)
    monkeypatch.setattr(learner, "grasp_maps", lambda hms: np.stack([before, after]))
    after[2, 23, 23] = 0.5
    assert learner.shift_reward(hm, hm, 22, 22) == pytest.approx(0.5 - 0.3)
    learner.config.shift_reward_feasible_only = False
    assert learner.shift_reward(hm, hm, 22, 22) == pytest.approx(0.6)


def test_add_computes_shift_reward(monkeypatch):
    learner = BerscheidLearner(small_config(), None, seed=0)
    monkeypatch.setattr(learner, "shift_reward", lambda s, s2, r, c: 0.25)
    obs = random_obs(np.random.default_rng(1))
    shift = Action(Primitive.SHIFT, 10, 11, learner.actions.to_params(Primitive.SHIFT, 3))
    learner.add(obs, shift, 0.0, obs, False, {"feasible": True})
    learner.add(obs, shift, 0.0, obs, False, {"feasible": False})  # rejected by validation: nothing moved
    grasp = Action(Primitive.GRASP, 12, 13, learner.actions.to_params(Primitive.GRASP, 40))
    learner.add(obs, grasp, 1.0, obs, True, {"feasible": True})
    rp = learner.replay
    assert len(rp) == 3
    assert rp.reward[:3].tolist() == [0.25, 0.0, 1.0]
    assert rp.cls[:3].tolist() == [3, 3, 40] and rp.primitive[:3].tolist() == [1, 1, 0]
    assert rp.pixel[2].tolist() == [12, 13] and bool(rp.done[2])
    np.testing.assert_allclose(rp.heightmaps(np.array([0]))[0, 3], obs.heightmap[3], atol=1e-4)


def test_decision_rule_and_masking(monkeypatch):
    cfg = small_config(grasp_threshold=0.5, act_on_objects=False)
    learner = BerscheidLearner(cfg, RejectRows(30), seed=0)
    obs = random_obs(np.random.default_rng(2))
    obs.mask[:] = False
    obs.mask[20:26, 40:46] = True  # an object in the feasible half
    g = np.full((48, H, W), 0.1, np.float32)
    s = np.zeros((8, H, W), np.float32)
    g[7, 40, 40] = 0.99  # best grasp, but infeasible (row >= 30)
    g[9, 10, 12] = 0.8  # best feasible grasp
    s[2, 5, 6] = 0.7
    monkeypatch.setattr(learner, "score_maps", lambda hm: {Primitive.GRASP: g, Primitive.SHIFT: s})
    a = learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (Primitive.GRASP, 10, 12)
    assert learner.actions.class_of(Primitive.GRASP, a.params) == 9 and a.q_value == pytest.approx(0.8)
    g[9, 10, 12] = 0.3  # best feasible grasp below the threshold: shift
    a = learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (Primitive.SHIFT, 5, 6)
    assert learner.actions.class_of(Primitive.SHIFT, a.params) == 2
    a = learner.act(obs, 0, 0, explore=False, grasp_only=True)
    assert (a.primitive, a.row, a.col) == (Primitive.GRASP, 10, 12)
    # exploring with epsilon 1: random feasible actions on the mask pixels
    for step in range(5):
        a = learner.act(obs, env_step=0, episode_step=step, explore=True)
        assert a.row < 30 and a.source == "random" and obs.mask[a.row, a.col]
    obs.mask[:] = False
    obs.mask[40:46, 40:46] = True  # only in the infeasible half: random feasible actions elsewhere
    a = learner.act(obs, env_step=0, episode_step=0, explore=True)
    assert a.row < 30


def test_the_search_goes_past_exact_rejections_and_then_to_the_other_primitive(monkeypatch):
    # The best grasps form a blob the arm cannot reach (rows >= 30): more of them than the exact check's
    # budget. The search skips the blob's neighbours of a failed candidate and finds the feasible grasp below
    # them in score order; the code before ran the blob's best one, which the env rejected, again and again.
    cfg = small_config(grasp_threshold=0.5, act_on_objects=False, exact_checks=3)
    validator = ExactRejectsRows(30)
    learner = BerscheidLearner(cfg, validator, seed=0)
    obs = random_obs(np.random.default_rng(2))
    g = np.full((48, H, W), 0.1, np.float32)
    g[7, 34:37, 40:43] = 0.99  # 9 unreachable candidates of one class (more than the budget), above the threshold
    g[9, 10, 12] = 0.8  # the best reachable grasp
    s = np.zeros((8, H, W), np.float32)
    s[2, 5, 6] = 0.7
    monkeypatch.setattr(learner, "score_maps", lambda hm: {Primitive.GRASP: g, Primitive.SHIFT: s})
    a = learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (Primitive.GRASP, 10, 12)
    assert validator.exact <= 2  # the blob cost one exact check (its neighbours within 2 cells are skipped)
    # Three places of unreachable grasps use up the budget (3): no grasp passes, so the best shift runs.
    g[9, 10, 12] = 0.1
    g[11, 40, 20] = g[12, 44, 60] = 0.98
    a = learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (Primitive.SHIFT, 5, 6)
    a = learner.act(obs, 0, 0, explore=False, grasp_only=True)  # grasp only: nothing passes, the best grasp
    assert a.primitive == Primitive.GRASP and a.row >= 30


def test_object_pixels_are_ranked_first(monkeypatch):
    learner = BerscheidLearner(small_config(grasp_threshold=0.5), RejectRows(30), seed=0)
    obs = random_obs(np.random.default_rng(2))
    obs.mask[:] = False
    obs.mask[20:26, 40:46] = True
    g = np.full((48, H, W), 0.1, np.float32)
    g[9, 10, 12] = 0.95  # the best feasible grasp, but on bare floor
    g[4, 22, 41] = 0.7  # the best one on the object
    g[5, 19, 39] = 0.9  # one cell outside the mask: inside the grown mask
    s = np.zeros((8, H, W), np.float32)
    monkeypatch.setattr(learner, "score_maps", lambda hm: {Primitive.GRASP: g, Primitive.SHIFT: s})
    a = learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (Primitive.GRASP, 19, 39)
    g[5, 19, 39] = 0.1
    a = learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (Primitive.GRASP, 22, 41)
    obs.mask[:] = False  # nothing seen: plain score order
    a = learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (Primitive.GRASP, 10, 12)


# ---------------------------------------------------------------------- updates and state
def fill(learner: BerscheidLearner, n: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for i in range(n):
        obs = random_obs(rng)
        if i % 3 == 2:
            a = Action(Primitive.SHIFT, int(rng.integers(H)), int(rng.integers(W)),
                       learner.actions.to_params(Primitive.SHIFT, int(rng.integers(8))))
            learner.replay.add(obs.heightmap, a.primitive, a.row, a.col, learner.actions.class_of(a.primitive, a.params),
                               a.params, float(rng.uniform(-0.5, 0.5)), False)
        else:
            a = learner.act(obs, env_step=i, episode_step=0, explore=True)
            learner.add(obs, a, float(rng.uniform() < 0.4) if a.primitive == Primitive.GRASP else 0.0, obs, False, {})


def test_update_smoke_20_steps():
    learner = BerscheidLearner(small_config(), None, seed=0)
    assert learner.update() == {}  # not enough data yet
    fill(learner, 24)
    before = [p.detach().clone() for p in learner.networks.parameters()]
    for _ in range(20):
        m = learner.update()
        assert m and all(math.isfinite(v) for v in m.values())
    assert m["num_updates"] == 20.0 and "grasp/loss" in m and "shift/loss" in m
    changed = [not torch.equal(a, b) for a, b in zip(before, learner.networks.parameters())]
    assert all(changed)


def test_state_dict_round_trip_resumes_bit_for_bit(tmp_path):
    a = BerscheidLearner(small_config(), None, seed=3)
    fill(a, 12)
    for _ in range(2):
        a.update()
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    b = BerscheidLearner(small_config(), None, seed=99)
    b.load_state_dict(state)
    a.save_replay(tmp_path / "replay.npz")
    b.load_replay(tmp_path / "replay.npz")
    assert not list(tmp_path.glob("*.tmp*"))
    assert len(b.replay) == len(a.replay) and b.num_updates == a.num_updates == 2
    np.testing.assert_array_equal(b.replay.height[: len(b.replay)], a.replay.height[: len(a.replay)])
    ma, mb = a.update(), b.update()
    assert ma == mb
    for pa, pb in zip(a.networks.parameters(), b.networks.parameters()):
        assert torch.equal(pa, pb)


def test_replay_ring_and_bad_file(tmp_path):
    learner = BerscheidLearner(small_config(replay_capacity=5), None, seed=0)
    hm = np.zeros((4, H, W), np.float32)
    for i in range(7):
        learner.replay.add(hm, Primitive.GRASP, i, i, 0, np.zeros(3), float(i), False)
    learner.save_replay(tmp_path / "r.npz")
    other = BerscheidLearner(small_config(replay_capacity=5), None, seed=0)
    other.load_replay(tmp_path / "r.npz")
    assert other.replay.reward[: len(other.replay)].tolist() == [2.0, 3.0, 4.0, 5.0, 6.0]  # oldest first
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match=re.escape("bad.npz")):
        other.load_replay(tmp_path / "bad.npz")


def test_export_and_load_policy(tmp_path):
    learner = BerscheidLearner(small_config(), None, seed=5)
    fill(learner, 8)
    learner.update()
    path = tmp_path / "policy.pt"
    learner.export_policy(path)
    data = torch.load(path, map_location="cpu", weights_only=True)
    assert data["format"] == POLICY_FORMAT and data["version"] == 1
    assert data["config"]["grasp_widths"] == [0.04, 0.06, 0.08]
    policy = load_berscheid_policy(path, None, seed=0)
    assert isinstance(policy, BerscheidPolicy) and policy.name == "berscheid"
    obs = random_obs(np.random.default_rng(4))
    ref = learner.score_maps(obs.heightmap)
    got = policy._scorer.score_maps(obs.heightmap)
    for p in ref:
        np.testing.assert_allclose(got[p], ref[p], rtol=0, atol=1e-6)
    policy.reset(0)
    a, b = policy.act(obs), learner.act(obs, 0, 0, explore=False)
    assert (a.primitive, a.row, a.col) == (b.primitive, b.row, b.col)
    np.testing.assert_array_equal(a.params, b.params)
    assert set(policy.last_q_maps) == {Primitive.GRASP, Primitive.SHIFT}

    # through the generic loader
    from picking.policies.registry import load_any_policy

    env = types.SimpleNamespace(validator=None)
    again = load_any_policy(path, env, seed=1)
    assert isinstance(again, BerscheidPolicy)


def test_bad_files_raise_value_error(tmp_path):
    from picking.policies.registry import load_any_policy

    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00 definitely not torch")
    other = tmp_path / "other.pt"
    torch.save({"format": "something.else", "networks": {}}, other)
    tensor = tmp_path / "tensor.pt"
    torch.save(torch.zeros(3), tensor)
    broken = tmp_path / "broken.pt"
    torch.save({"format": POLICY_FORMAT, "version": 1, "config": small_config().to_dict(), "networks": {}}, broken)
    for path in (junk, other, tensor, broken):
        with pytest.raises(ValueError, match=path.name):
            load_berscheid_policy(path, None)
        with pytest.raises(ValueError, match=path.name):
            load_any_policy(path, types.SimpleNamespace(validator=None))
    with pytest.raises(FileNotFoundError):
        load_any_policy(tmp_path / "missing.pt", types.SimpleNamespace(validator=None))


def test_loader_dispatches_hybrid_sac(tmp_path, monkeypatch):
    from picking.policies.registry import load_any_policy

    seen = {}

    class FakeHybrid:
        @classmethod
        def from_checkpoint(cls, checkpoint, validator, seed, decisions=None):
            seen.update(checkpoint=checkpoint, validator=validator, seed=seed, decisions=decisions)
            return "hybrid"

    module = types.ModuleType("picking.policies.hybrid_sac.policy")
    module.HybridSACPolicy = FakeHybrid
    monkeypatch.setitem(sys.modules, "picking.policies.hybrid_sac.policy", module)
    path = tmp_path / "hybrid.pt"
    torch.save({"format": "picking.hybrid_sac", "version": 1, "networks": {}}, path)
    marker = object()
    assert load_any_policy(path, types.SimpleNamespace(validator=marker), seed=7) == "hybrid"
    assert seen["validator"] is marker and seen["seed"] == 7 and seen["checkpoint"]["format"] == "picking.hybrid_sac"
    assert seen["decisions"] == {}  # the file's own decision rules


@pytest.mark.slow
def test_learner_acts_in_the_env(make_env):
    """One greedy and one exploring decision on the real cell, then one env step with the result."""
    env = make_env("cube_center")
    learner = BerscheidLearner(small_config(), env.validator, seed=0)
    obs, _ = env.reset(0)
    a = learner.act(obs, env_step=0, episode_step=0, explore=True)
    assert env.validator.batch_feasible(a.primitive, a.params[None], obs.heightmap, np.array([[a.row, a.col]]))[0]
    obs2, reward, terminated, _, info = env.step(a)
    learner.add(obs, a, reward, obs2, terminated, info)
    assert len(learner.replay) == 1 and learner.last_reward is not None


# ---------------------------------------------------------------------- generic rules and exploration
def _greedy_policy(tmp_path, **config):
    learner = BerscheidLearner(small_config(**config), None, seed=5)
    path = tmp_path / "policy.pt"
    learner.export_policy(path)
    return path


def test_the_greedy_baseline_does_not_repeat_an_action_that_changed_nothing(tmp_path, monkeypatch):
    """The generic rules (ours, shipped): the same scene after a failed grasp gets another grasp, away from
    the first; --decisions paper (Berscheid's rule alone) repeats it."""
    from picking.policies.berscheid.configuration import DECISION_MODES

    path = _greedy_policy(tmp_path, act_on_objects=False)
    obs = random_obs(np.random.default_rng(3))
    g = np.full((48, H, W), 0.1, np.float32)
    g[5, 20, 30] = 0.95
    g[5, 21, 30] = 0.94  # next to it: the same neighbourhood
    g[9, 40, 60] = 0.9
    maps = {Primitive.GRASP: g, Primitive.SHIFT: np.zeros((8, H, W), np.float32)}
    chosen = {}
    for mode in ("shipped", "paper"):
        policy = BerscheidPolicy(RejectRows(99), torch.load(path, weights_only=True), 0, DECISION_MODES[mode])
        monkeypatch.setattr(policy._scorer, "score_maps", lambda hm: maps)
        policy.reset(0)
        actions = [policy.act(obs), policy.act(obs)]  # the mask did not change: the first grasp failed
        chosen[mode] = [(a.row, a.col) for a in actions]
        assert {a.source for a in actions} == {"berscheid"}
    assert chosen == {"shipped": [(20, 30), (40, 60)], "paper": [(20, 30), (20, 30)]}


def test_when_nothing_passes_the_baseline_searches_on_before_a_rejected_grasp(tmp_path, monkeypatch):
    """stuck_exact_checks (ours, shipped): past its exact-check budget the baseline goes on down the whole
    map's score order and finds its next-best feasible grasp; the paper's rule issues the best grasp, which the
    env rejects."""
    from picking.policies.berscheid.configuration import DECISION_MODES

    path = _greedy_policy(tmp_path, act_on_objects=False, exact_checks=3)
    obs = random_obs(np.random.default_rng(2))
    g = np.full((48, H, W), 0.1, np.float32)
    g[7, 34, 40] = g[11, 40, 20] = g[12, 44, 60] = 0.98  # three unreachable places use up the budget
    g[3, 12, 12] = 0.2  # the best reachable grasp, far down the order
    maps = {Primitive.GRASP: g, Primitive.SHIFT: np.zeros((8, H, W), np.float32)}
    rows = {}
    for mode in ("shipped", "paper"):
        policy = BerscheidPolicy(ExactRejectsRows(30), torch.load(path, weights_only=True), 0, DECISION_MODES[mode])
        monkeypatch.setattr(policy._scorer, "score_maps", lambda hm: maps)
        a = policy.act(obs, grasp_only=True)
        rows[mode] = (a.row, a.col)
    assert rows == {"shipped": (12, 12), "paper": (34, 40)}


def test_the_baselines_training_explores_with_the_heuristic_and_its_own_random_actions(monkeypatch):
    """Settles who applies epsilon when the baseline trains: both, by design. The env worker hands a step to
    the heuristic with probability epsilon (the same teacher as hybrid SAC's), and of the learner's own steps
    the baseline takes a uniformly random feasible action with probability epsilon (Berscheid et al.'s
    exploration). At epsilon 0.5: half the heuristic's, a quarter random, a quarter greedy."""
    import picking.env
    from picking.policies.heuristic import HeuristicPolicy
    from picking.workers import EnvWorker

    rng = np.random.default_rng(0)
    observation = random_obs(rng)

    class FakeEnv:
        def __init__(self, scene, mode):
            self.validator = RejectRows(99)

        def reset(self, seed):
            return observation, {}

        def step(self, action):
            info = {"feasible": True, "effective": False}
            return observation, 0.0, False, False, info

    monkeypatch.setattr(picking.env, "PickingEnv", FakeEnv)
    monkeypatch.setattr(HeuristicPolicy, "act", lambda self, obs, step=0, grasp_only=False:
                        Action(Primitive.GRASP, 1, 1, np.zeros(3), source="heuristic"))
    learner = BerscheidLearner(small_config(epsilon_start=0.5, epsilon_end=0.5, explore_top_k=1), RejectRows(99), 0)
    monkeypatch.setattr(learner, "score_maps", lambda hm: {Primitive.GRASP: np.zeros((48, H, W), np.float32),
                                                           Primitive.SHIFT: np.zeros((8, H, W), np.float32)})
    worker = EnvWorker("unused", "berscheid", 0, 0, 0.0, learner=learner)
    sources = [t["source"] for t in worker.run(None, 400, 0)["transitions"]]
    share = {s: sources.count(s) / len(sources) for s in ("heuristic", "random", "berscheid")}
    assert abs(share["heuristic"] - 0.5) < 0.08 and abs(share["random"] - 0.25) < 0.08, share
    assert abs(share["berscheid"] - 0.25) < 0.08, share
