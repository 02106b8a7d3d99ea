"""The training loop end to end with a tiny budget: it learns from real episodes, checkpoints atomically,
and a stopped run resumed from its checkpoint ends in exactly the state of an uninterrupted run."""

from __future__ import annotations

import io
import json
import re
import time

import pytest
import torch

from picking.training import TrainConfig, Trainer

SCENE = "scenes/cube_center.yaml"  # one cube: short episodes


def _config(steps: int, algo: str = "hybrid_sac") -> TrainConfig:
    return TrainConfig(scene=SCENE, algo=algo, steps=steps, workers=0, warmup_steps=2, batch_size=2,
                       updates_per_step=1.0, checkpoint_every_s=1e9, seed=3)


def _weights(trainer: Trainer) -> dict:
    return trainer.learner.state_dict()


def _assert_same(a, b, path="state"):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif torch.is_tensor(a):
        assert torch.equal(a, b), path
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


@pytest.mark.parametrize("algo", ["hybrid_sac", "berscheid"])
def test_training_smoke_writes_checkpoint_and_policy(tmp_path, algo):
    trainer = Trainer(_config(4, algo), tmp_path / "run", progress=False)
    summary = trainer.train()
    assert summary["env_steps"] >= 4 and summary["updates"] >= 1
    run = tmp_path / "run"
    for name in ("checkpoint.pt", "replay.npz", "policy.pt", "metrics.jsonl", "config.json"):
        assert (run / name).is_file(), name
    assert not list(run.glob("*.tmp*")), "a temporary file was left behind"
    lines = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert lines[-1]["env_step"] == summary["env_steps"]
    assert "policy_grasp_success_100" in lines[-1]  # the learner's own grasps, apart from the heuristic's
    data = torch.load(run / "policy.pt", map_location="cpu", weights_only=True)
    assert data["format"] == f"picking.{algo}"
    from picking.recording import verify_recording

    ok, message = verify_recording(run / "metrics.rrd")  # rebuilt at each checkpoint: a kill leaves a whole file
    assert ok, message


def test_resume_equals_uninterrupted(tmp_path):
    straight = Trainer(_config(6), tmp_path / "straight", progress=False)
    straight.train()
    first = Trainer(_config(3), tmp_path / "resumed", progress=False)
    first.train()
    resumed = Trainer(_config(6), tmp_path / "resumed", progress=False)
    assert resumed.env_steps == first.env_steps and resumed.updates == first.updates
    resumed.train()
    assert resumed.env_steps == straight.env_steps and resumed.updates == straight.updates
    assert len(resumed.episodes) == len(straight.episodes)
    _assert_same(_weights(resumed), _weights(straight))


def test_wall_time_budget_stops_at_an_episode_end(tmp_path):
    config = _config(50)
    config.max_minutes = 1e-6  # spent after the first step: that round finishes the episode, then it stops
    trainer = Trainer(config, tmp_path / "run", progress=False)
    summary = trainer.train()
    # the first round may end an episode before the budget is looked at; the round after is the last
    assert 1 <= summary["env_steps"] < 50 and 1 <= summary["episodes"] <= 2
    assert sum(e["actions"] for e in trainer.episodes) == summary["env_steps"], "stopped inside an episode"
    resumed = Trainer(config, tmp_path / "run", progress=False)  # past the budget: plays nothing more
    assert resumed.train()["env_steps"] == summary["env_steps"]


def test_resume_refuses_another_algo(tmp_path):
    Trainer(_config(1), tmp_path / "run", progress=False).train()
    with pytest.raises(ValueError, match="hybrid_sac"):
        Trainer(_config(2, "berscheid"), tmp_path / "run", progress=False)


@pytest.mark.parametrize("algo", ["hybrid_sac", "berscheid"])
def test_training_with_a_ray_worker(tmp_path, algo):
    ray = pytest.importorskip("ray")
    config = _config(3, algo)
    config.workers, config.warmup_steps = 1, 1
    try:
        summary = Trainer(config, tmp_path / "run", progress=False).train()
    finally:
        ray.shutdown()
    assert summary["env_steps"] >= 3 and (tmp_path / "run" / "policy.pt").is_file()


def test_learner_catch_up_is_capped_per_round():
    # After --updates-per-step is raised on a resume, the updates due spread over rounds (checkpoints keep
    # coming) instead of one round running them all; every round still runs at least one.
    class SlowLearner:
        def update(self):
            time.sleep(0.02)
            return {"critic_loss": 1.0}

    trainer = Trainer.__new__(Trainer)  # only the update loop: no scene, no workers
    trainer.learner, trainer.updates = SlowLearner(), 0
    trainer._updates(1000, budget_s=0.1)
    assert 1 <= trainer.updates < 20
    before = trainer.updates
    trainer._updates(5, budget_s=0.0)
    assert trainer.updates == before + 1
    trainer._updates(3)
    assert trainer.updates == before + 4


def test_rejected_actions_never_reach_the_replay_memory(tmp_path):
    import numpy as np

    trainer = Trainer(_config(4), tmp_path / "run", progress=False)
    hm = np.zeros((4, 60, 80), np.float32)
    base = {"heightmap": hm, "primitive": 0, "pixel": (5, 5), "params": np.zeros(3, np.float32), "reward": 0.0,
            "next_heightmap": hm, "done": False, "step": 0, "source": "policy", "effective": False,
            "next_mask": np.ones((2, 60, 80), bool), "episode": 0}
    trainer.record({**base, "feasible": False})
    assert len(trainer.learner.replay) == 0 and trainer.rejected == 1 and trainer.env_steps == 1
    assert list(trainer.policy_rejected_window) == [1.0] and not trainer.grasp_window
    trainer.record({**base, "feasible": True, "reward": 1.0})
    assert len(trainer.learner.replay) == 1 and list(trainer.policy_grasp_window) == [1.0]
    trainer.config.store_rejected = True  # the code before: stored as r = 0, s' = s
    trainer.record({**base, "feasible": False})
    assert len(trainer.learner.replay) == 2
    # the learner's grasp choices: rejected, held; the heuristic's and the learner's shifts do not count
    assert list(trainer.policy_grasp_attempt_window) == [0.0, 1.0, 0.0]
    trainer.record({**base, "feasible": True, "reward": 1.0, "source": "heuristic"})
    trainer.record({**base, "feasible": True, "primitive": 1, "params": np.zeros(5, np.float32)})
    assert list(trainer.policy_grasp_attempt_window) == [0.0, 1.0, 0.0]
    assert trainer._log({}, io.StringIO())["policy_grasp_attempts_held_100"] == pytest.approx(100 / 3)


def test_update_cost_benchmark_runs():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "benchmarks/bench_policy.py", "--threads", "1", "--repeats", "1",
                          "--update-repeats", "1", "--skip-fp32-update", "--variants", "paper,ours"],
                         capture_output=True, text=True, timeout=600, check=True).stdout
    result = json.loads(out)
    precision = result["variants_precision"]  # bf16 only where the CPU has it natively
    assert result[f"update_{precision}_paper"]["min_ms"] > 0 and result[f"update_{precision}_ours"]["min_ms"] > 0


def test_network_benchmark_runs():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "benchmarks/bench_policy.py", "--network", "--threads", "1", "--repeats", "1"],
                         capture_output=True, text=True, timeout=600, check=True).stdout
    result = json.loads(out)["network_per_decision"]
    # the heads at 760 of 4,800 pixels: more than the encoders alone, less than half the whole maps
    assert result["encoders_only"]["gflop"] < result["sparse_heads"]["gflop"] < result["whole_maps"]["gflop"] / 2
    assert result["sustained_gflop_per_s"]["matmul_2048"] > 0


def test_network_sizes_scale_the_flops_and_parse_in_both_benchmarks(monkeypatch):
    """--sizes WxH: the encoder's FLOPs go with the square of its width (counted, not timed); critic_fit's
    variants take the same size after an @."""
    import importlib.util
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "benchmarks/bench_policy.py", "--network", "--threads", "1", "--repeats", "1",
                          "--sizes", "64x256,32x128"], capture_output=True, text=True, timeout=600, check=True).stdout
    blocks = json.loads(out)["network_per_decision"]
    ratio = blocks["32x128"]["encoders_only"]["gflop"] / blocks["64x256"]["encoders_only"]["gflop"]
    assert 0.2 < ratio < 0.3 and blocks["32x128"]["parameters_per_fcn"] < blocks["64x256"]["parameters_per_fcn"] / 3
    monkeypatch.syspath_prepend("benchmarks")  # the script imports its neighbour critic_auc, as when run
    spec = importlib.util.spec_from_file_location("critic_fit", "benchmarks/critic_fit.py")
    critic_fit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(critic_fit)
    assert critic_fit.variant_settings("ours@32x128")["encoder_width"] == 32
    assert "encoder_width" not in critic_fit.variant_settings("ours")
    with pytest.raises(ValueError, match="WIDTHxHEADS"):
        critic_fit.variant_settings("ours@wide")


def test_second_trainer_at_the_same_out_is_refused(tmp_path):
    from picking.training import TrainingError

    first = Trainer(_config(2), tmp_path / "run", progress=False)
    with pytest.raises(TrainingError, match="another picking-cli train is running"):
        Trainer(_config(2), tmp_path / "run", progress=False)
    first.release()
    Trainer(_config(2), tmp_path / "run", progress=False).release()  # free again


def test_bad_run_folders_and_checkpoints_are_one_line_errors(tmp_path):
    from picking.training import TrainingError

    (tmp_path / "file").write_text("x")
    with pytest.raises(TrainingError, match="is a file"):
        Trainer(_config(2), tmp_path / "file", progress=False)
    from picking.typed_yaml import ConfigError

    with pytest.raises(ConfigError, match="'steps': 0 is out of range"):  # the field's own range, declared with it
        Trainer(_config(0), tmp_path / "zero", progress=False)
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")  # empty (a disk filled up)
    with pytest.raises(TrainingError, match=re.escape("checkpoint.pt: not a readable training checkpoint")):
        Trainer(_config(2), run, progress=False)
    trainer = Trainer(_config(2), tmp_path / "ok", progress=False)
    trainer.train()
    (tmp_path / "ok" / "replay.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(TrainingError, match=re.escape("replay.npz")):
        Trainer(_config(4), tmp_path / "ok", progress=False)
    (tmp_path / "ok" / "replay.npz").unlink()
    with pytest.raises(TrainingError, match=re.escape("replay.npz: missing")):
        Trainer(_config(4), tmp_path / "ok", progress=False)


def test_periodic_checkpoints_fall_at_episode_ends(tmp_path, monkeypatch):
    """A checkpoint inside an episode would make a resumed run replay that episode's first steps."""
    config = _config(8)
    config.checkpoint_every_s = 0.0  # due after every round
    seen = []
    original = Trainer.checkpoint

    def checkpoint(self):
        seen.append((self.env_steps, sum(e["actions"] for e in self.episodes)))
        original(self)

    monkeypatch.setattr(Trainer, "checkpoint", checkpoint)
    Trainer(config, tmp_path / "run", progress=False).train()
    assert len(seen) >= 2 and all(steps == played for steps, played in seen), seen


def test_collect_writes_a_replay_of_feasible_transitions_with_episodes(tmp_path):
    from picking.collect import CollectConfig, collect
    from picking.policies.hybrid_sac.replay import ReplayMemory

    summary = collect(CollectConfig(scene=SCENE, steps=3, workers=1, seed=2, random_yaw_share=1.0), tmp_path / "ds")
    memory = ReplayMemory.load(tmp_path / "ds" / "replay.npz")
    assert len(memory) == summary["stored"] == summary["steps"] - summary["rejected"]
    assert (memory.episode[: len(memory)] >= 0).all()
    assert json.loads((tmp_path / "ds" / "collect.json").read_text())["stored"] == len(memory)
    assert not list((tmp_path / "ds").glob("part-*"))


def test_a_rejected_learner_action_is_replaced_by_the_heuristic(tmp_path):
    """With the heuristic fallback, a learner action that validation rejects never runs: the heuristic's runs in
    its place, and the learner's rejection still counts."""
    from picking.action_space import Primitive
    from picking.primitives import Action
    from picking.workers import EnvWorker

    trainer = Trainer(_config(4), tmp_path / "run", progress=False)
    worker = EnvWorker(SCENE, "hybrid_sac", 0, 3, 0.0, trainer.learner, heuristic_fallback=True)
    import numpy as np

    into_the_wall = Action(Primitive.GRASP, 30, 79, np.zeros(3), source="policy")  # the hand across the +y wall
    trainer.learner.act = lambda *args, **kwargs: into_the_wall
    trainer.learner.config.epsilon = lambda step: 0.0  # always the learner
    out = worker.run(None, 1, 0)
    (tr,) = out["transitions"]
    assert tr["learner_rejected"] and tr["source"] == "heuristic" and tr["feasible"]
    trainer.record(tr)
    assert list(trainer.policy_rejected_window) == [1.0] and trainer.rejected == 0
    # the heuristic's grasp held or not, the learner's grasp choice held nothing
    assert tr["learner_primitive"] == 0 and list(trainer.policy_grasp_attempt_window) == [0.0]
    assert list(trainer.policy_grasp_window) == []
    worker.handoffs.fallback = False  # without the fallback: the rejected action is stepped
    worker.obs = None
    (tr,) = worker.run(None, 1, 1)["transitions"]
    assert not tr["learner_rejected"] and tr["source"] == "policy" and not tr["feasible"]


LISTENERS = r"""
import json, types, psutil
from picking.training import Trainer, TrainConfig
Trainer._workers(types.SimpleNamespace(config=TrainConfig(workers=1)))  # the path picking-cli train takes
import ray
ray.get(ray.remote(lambda: 1).remote())  # a worker process up as well
me = psutil.Process()
pids = {me.pid} | {c.pid for c in me.children(recursive=True)}
found = [(c.laddr.ip, c.pid) for c in psutil.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN and c.pid in pids]
print(json.dumps(found))
ray.shutdown()
"""


def test_local_ray_listens_on_loopback_only():
    import os
    import subprocess
    import sys

    pytest.importorskip("ray")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}  # as a user runs it
    out = subprocess.run([sys.executable, "-c", LISTENERS], capture_output=True, text=True, timeout=120, env=env,
                         check=True).stdout
    found = json.loads(out.strip().splitlines()[-1])
    assert found, "no Ray server found listening"
    assert all(ip in ("127.0.0.1", "::1", "::ffff:127.0.0.1") for ip, _ in found), found


def test_one_config_path_defaults_file_flags_set(tmp_path, capsys):
    """picking-cli train resolves TrainConfig's defaults < --config < flags < --set, strictly, and writes it."""
    from cli.main import main

    config = tmp_path / "run.yaml"
    config.write_text("steps: 50\nworkers: 0\nseed: 4\npolicy:\n  alpha_lr: 0.002\n  tabu: false\n")
    assert main(["train", "--out", str(tmp_path / "r"), "--config", str(config), "--steps", "60",
                 "--set", "seed=5", "--set", "policy.alpha_lr=0.003", "--print-config"]) == 0
    resolved = json.loads(capsys.readouterr().out)
    train, policy = resolved["train"], resolved["policy"]
    assert (train["steps"], train["workers"], train["seed"], train["scene"]) == (60, 0, 5, "train")
    assert train["policy"] == {"alpha_lr": 0.003, "tabu": False}
    assert (policy["alpha_lr"], policy["tabu"], policy["seed"], policy["lr"]) == (0.003, False, 5, 1e-4)
    for bad, where in ((["--set", "policy.nosuch=1"], "policy.nosuch"), (["--set", "stepz=3"], "stepz"),
                       (["--set", "steps=many"], "steps")):
        assert main(["train", "--out", str(tmp_path / "r"), "--print-config", *bad]) == 2
        assert where in capsys.readouterr().err


def test_config_files_in_configs_load(tmp_path, capsys):
    from cli.main import main
    from picking.policies.hybrid_sac.configuration import PAPER

    assert main(["train", "--out", str(tmp_path / "r"), "--config", "configs/paper.yaml", "--print-config"]) == 0
    policy = json.loads(capsys.readouterr().out)["policy"]
    assert {k: policy[k] for k in PAPER} == PAPER  # the file is configuration.PAPER
    assert main(["train", "--out", str(tmp_path / "r"), "--config", "configs/final.yaml", "--print-config"]) == 0
    final = json.loads(capsys.readouterr().out)
    # one command in 3 h: demonstrations, then online; networks of a third of the paper's FLOPs
    assert (final["train"]["max_minutes"], final["train"]["algo"]) == (180, "hybrid_sac")
    assert final["train"]["demo_steps"] > 0 and final["train"]["pretrain_updates"] > 0 and final["train"]["steps"] > 0
    assert (final["policy"]["encoder_width"], final["policy"]["head_channels"]) == (32, 128)
    assert main(["train", "--out", str(tmp_path / "r"), "--config", "configs/final-online.yaml",
                 "--print-config"]) == 0
    train = json.loads(capsys.readouterr().out)["train"]
    assert (train["max_minutes"], train["learner_threads"], train["algo"]) == (180, 2, "hybrid_sac")
    assert main(["train", "--out", str(tmp_path / "r"), "--config", "configs/final-berscheid.yaml",
                 "--print-config"]) == 0
    baseline = json.loads(capsys.readouterr().out)["train"]
    # the same budget and flags as ours, and the fixes that are not specific to our method
    assert {k: v for k, v in baseline.items() if k != "algo"} == {k: v for k, v in train.items() if k != "algo"}
    assert baseline["algo"] == "berscheid" and baseline["heuristic_fallback"] and not baseline["store_rejected"]
    assert main(["train", "--out", str(tmp_path / "r"), "--config", "configs/demos.yaml", "--print-config"]) == 0
    demos = json.loads(capsys.readouterr().out)
    # 30,000 env steps in all (demonstrations and online), networks of at most a third of the paper's FLOPs
    assert demos["train"]["demo_steps"] + demos["train"]["steps"] >= 30_000
    assert (demos["policy"]["encoder_width"], demos["policy"]["head_channels"]) == (32, 128)


def test_the_run_folder_keeps_the_resolved_config(tmp_path):
    trainer = Trainer(TrainConfig(scene=SCENE, steps=2, workers=0, learner_threads=2, policy={"alpha_lr": 0.002},
                                  batch_size=2, warmup_steps=1, seed=3), tmp_path / "run", progress=False)
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["learner_threads"] == 2 and saved["policy"] == {"alpha_lr": 0.002}
    assert trainer.learner.config.alpha_lr == 0.002


def test_a_spent_budget_says_so_and_a_new_one_is_recorded(tmp_path, capsys):
    """Resuming a run whose --steps or --max-minutes is spent says so in one line and how to go on; the
    configuration of the command that resumes (a larger budget) is what config.json records."""
    from cli.main import main

    out = tmp_path / "run"
    Trainer(_config(1), out, progress=False).train()
    base = ["train", "--out", str(out), "--scene", SCENE, "--workers", "0", "--set", "warmup_steps=2",
            "--set", "batch_size=2", "--no-progress"]
    assert main([*base, "--steps", "1"]) == 0
    err = capsys.readouterr().err
    assert "nothing to do" in err and "larger --steps" in err
    assert main([*base, "--steps", "5", "--max-minutes", "0.001"]) == 0
    err = capsys.readouterr().err
    assert "spent its wall-time budget" in err and "larger --max-minutes" in err
    saved = json.loads((out / "config.json").read_text())
    assert (saved["steps"], saved["max_minutes"]) == (5, 0.001)


def test_demonstrations_are_collected_once_pretrained_on_and_mixed_into_each_batch(tmp_path, monkeypatch):
    """demo_steps: the heuristic's episodes first (their own seeds), then pretrain_updates on them alone, then
    online training with both memories; a resume neither collects nor pretrains again."""
    import dataclasses

    config = dataclasses.replace(_config(4), demo_steps=6, demo_workers=1, pretrain_updates=3, demo_share=0.5)
    trainer = Trainer(config, tmp_path / "run", progress=False)
    from picking.policies.hybrid_sac.replay import ReplayMemory

    sampled, merge = [], ReplayMemory.merge_batches  # rows per memory in each update's batch

    def spy(parts):
        sampled.append([len(p["reward"]) for p in parts])
        return merge(parts)

    monkeypatch.setattr(ReplayMemory, "merge_batches", staticmethod(spy))
    summary = trainer.train()
    dataset = tmp_path / "run" / "demonstrations"
    collected = json.loads((dataset / "collect.json").read_text())
    assert collected["config"]["seed"] != config.seed  # their own seed stream
    assert summary["demonstrations"] == collected["stored"] > 0
    assert summary["pretrain_updates"] == 3 and summary["updates"] >= 1
    assert sampled[:3] == [[2]] * 3  # pretraining: every row from the demonstrations
    assert [1, 1] in sampled[3:]  # online, once its replay holds a batch: half and half
    assert trainer.learner.demonstrations.demo[: summary["demonstrations"]].all()
    mtime = (dataset / "replay.npz").stat().st_mtime_ns
    resumed = Trainer(dataclasses.replace(config, steps=6), tmp_path / "run", progress=False).train()
    assert (dataset / "replay.npz").stat().st_mtime_ns == mtime and resumed["pretrain_updates"] == 3
    # Several dataset folders, comma-separated, are one demonstration memory with their episodes apart.
    both = Trainer(dataclasses.replace(config, demo_steps=0, demonstrations=f"{dataset}, {dataset / 'replay.npz'}",
                                       pretrain_updates=1, steps=1), tmp_path / "both", progress=False)
    both_summary = both.train()
    assert both_summary["demonstrations"] == 2 * collected["stored"]
    # the env steps the heuristic played for them, rejected ones too (each folder's collect.json)
    assert both_summary["demonstration_env_steps"] == 2 * collected["steps"] >= both_summary["demonstrations"]
    episodes = both.learner.demonstrations.episode[: 2 * collected["stored"]]
    assert len(set(episodes[collected["stored"]:]) & set(episodes[: collected["stored"]])) == 0


def test_demonstration_errors_are_one_line(tmp_path):
    import dataclasses

    from picking.training import TrainingError

    missing = dataclasses.replace(_config(2), demonstrations=str(tmp_path / "nowhere"))
    with pytest.raises(TrainingError, match=r"demonstrations .*nowhere: no replay.npz there"):
        Trainer(missing, tmp_path / "a", progress=False).train()
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "replay.npz").write_bytes(b"not a memory")
    broken = dataclasses.replace(_config(2), demonstrations=str(tmp_path / "data"))
    with pytest.raises(TrainingError, match="not a replay memory of picking-cli collect"):
        Trainer(broken, tmp_path / "b", progress=False).train()


def test_training_seeds_never_reach_the_evaluation_seeds():
    from picking.episode import training_episode_seed

    seeds = {training_episode_seed(s, w, k) for s in (0, 1, 7) for w in range(4) for k in range(0, 100_000, 997)}
    assert min(seeds) >= 10_000_000 and len(seeds) == 3 * 4 * len(range(0, 100_000, 997))


def test_a_run_stopped_while_collecting_counts_that_time_when_resumed(tmp_path, monkeypatch):
    """Its first checkpoint comes after the collection: the time spent collecting is noted beside it, so the
    resumed run's wall-time budget (max_minutes) still counts it."""
    import dataclasses

    from picking import collect as collect_module
    from picking import demonstrations

    monkeypatch.setattr(demonstrations, "WALL_NOTE_EVERY_S", 0.05)

    def stopped(config, folder, show_progress=False):
        time.sleep(0.6)
        raise KeyboardInterrupt

    monkeypatch.setattr(collect_module, "collect", stopped)
    config = dataclasses.replace(_config(2), demo_steps=4)
    first = Trainer(config, tmp_path / "run", progress=False)
    with pytest.raises(KeyboardInterrupt):
        first.train()
    first.release()
    assert not (tmp_path / "run" / "checkpoint.pt").exists()
    assert 0.4 <= Trainer(config, tmp_path / "run", progress=False).wall_s < 30


def test_a_stopped_collection_goes_on_after_its_chunks_and_writes_the_same_dataset(tmp_path, monkeypatch):
    """picking.collect writes chunks at episode ends; a collection stopped after its first chunk and run
    again plays only what is left and merges into the dataset an uninterrupted one writes, bit for bit.
    Chunks of other arguments are refused."""
    import numpy as np

    from picking import collect as collect_module
    from picking.collect import CollectConfig, collect
    from picking.policies.hybrid_sac.replay import ReplayMemory

    monkeypatch.setattr(collect_module, "CHUNK_STEPS", 2)  # an episode or two per chunk
    config = CollectConfig(scene=SCENE, steps=5, workers=1, seed=4)
    whole = collect(config, tmp_path / "whole")

    played_episodes = []
    real_play = collect_module._play

    def stop_after_first_chunk(*args):
        from picking.env import PickingEnv

        real_reset = PickingEnv.reset

        def reset(env, seed):
            played_episodes.append(seed)
            if collect_module._chunks(tmp_path / "cut", 0):  # the first chunk is on disk: stop
                raise KeyboardInterrupt
            return real_reset(env, seed)

        monkeypatch.setattr(PickingEnv, "reset", reset)
        try:
            return real_play(*args)
        finally:
            monkeypatch.setattr(PickingEnv, "reset", real_reset)

    monkeypatch.setattr(collect_module, "_play", stop_after_first_chunk)
    with pytest.raises(KeyboardInterrupt):
        collect(config, tmp_path / "cut")
    first = collect_module._chunks(tmp_path / "cut", 0)
    assert len(first) == 1 and not (tmp_path / "cut" / "replay.npz").exists()
    monkeypatch.setattr(collect_module, "_play", real_play)
    with pytest.raises(ValueError, match="another collection"):
        collect(CollectConfig(scene=SCENE, steps=5, workers=1, seed=5), tmp_path / "cut")
    resumed = collect(config, tmp_path / "cut")
    assert (resumed["steps"], resumed["stored"], resumed["rejected"]) == (
        whole["steps"], whole["stored"], whole["rejected"])
    a, b = (ReplayMemory.load(tmp_path / d / "replay.npz") for d in ("whole", "cut"))
    for name in ("rgb", "height", "next_height", "primitive", "pixel", "params", "reward", "episode", "effective"):
        np.testing.assert_array_equal(getattr(a, name)[: len(a)], getattr(b, name)[: len(b)], err_msg=name)
    assert not list((tmp_path / "cut").glob("part-*"))
