"""A fixed dataset of heuristic transitions, collected once by env workers, for offline benchmarks.

``picking-cli collect --out DIR --steps N --workers K`` plays episodes of a scene with the change-detection
heuristic alone (no learner), a share of its grasps given a uniformly random yaw (``random_yaw_share``,
ours) so the data hold aligned and misaligned grasps of the same objects, and writes DIR/replay.npz in
the hybrid SAC replay format: only actions that validation accepted (a rejected action never moved the
robot, so it says nothing about the scene), each with its episode number, the next state's object
pixels as its bootstrap mask, and for shifts whether they moved the objects. ``benchmarks/critic_fit.py``
fits critics on it, its episodes split into train and held out.

Every worker plays its own episode seeds (:func:`picking.episode.training_episode_seed`, never an evaluation
seed) and writes its part
atomically; the parts are merged in worker order, so a dataset depends only on its arguments. An interrupted
collection (Ctrl-C, SIGTERM: :class:`Interrupted`) stops its workers and leaves the folder as it was before,
without parts; a rerun writes the whole dataset again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing
import signal
import time
from pathlib import Path

from picking import atomic

PART = "part-{worker}.npz"


@dataclasses.dataclass
class CollectConfig:
    scene: str = "train"  # scene file or name
    steps: int = 2000  # env steps in all (each worker plays its share, then finishes its episode)
    workers: int = 2  # processes, one env each
    seed: int = 0  # episode seeds and the heuristic's draws
    noise: float = 0.3  # the heuristic's exploration noise (training's heuristic_noise)
    random_yaw_share: float = 0.5  # share of grasps with a uniformly random yaw (ours)
    object_margin_cells: int = 1  # the next state's object mask is grown by this for the bootstrap mask


class Interrupted(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: the workers are stopped and nothing half-done stays on disk."""


def _on_sigterm(signum, frame) -> None:
    raise Interrupted()


def _ignore_interrupts() -> None:
    """Pool workers leave Ctrl-C to the parent, which stops them (no traceback from each)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _play(config: CollectConfig, worker: int, steps: int, out: str) -> dict:
    import torch

    torch.set_num_threads(1)
    from picking.env import PickingEnv
    from picking.episode import training_episode_seed
    from picking.perception import bootstrap_masks
    from picking.policies.heuristic import HeuristicPolicy
    from picking.policies.hybrid_sac.replay import ReplayMemory

    env = PickingEnv(config.scene, mode="train")
    heuristic = HeuristicPolicy(env.validator, noise=config.noise, random_yaw_share=config.random_yaw_share)
    memory = ReplayMemory(capacity=steps + 400, heightmap_shape=env.reference.shape[-2:])
    played = rejected = episodes = 0
    start = time.perf_counter()
    while played < steps:
        seed = training_episode_seed(config.seed, worker, episodes)
        obs, _ = env.reset(seed)
        heuristic.reset(seed)
        step, done = 0, False
        while not done:
            action = heuristic.act(obs)
            next_obs, reward, terminated, truncated, info = env.step(action)
            if info["feasible"]:
                mask = bootstrap_masks(next_obs.mask, config.object_margin_cells)
                memory.add(obs.heightmap, action.primitive, (action.row, action.col), action.params, reward,
                           next_obs.heightmap, terminated, step, next_masks=mask,
                           episode=worker * 1_000_000 + episodes, effective=info["effective"])
            else:
                rejected += 1
            played += 1
            step += 1
            obs, done = next_obs, terminated or truncated
            if len(memory) >= memory.capacity:
                break
        episodes += 1
    memory.save(out)
    return {"worker": worker, "steps": played, "stored": len(memory), "rejected": rejected,
            "episodes": episodes, "wall_s": round(time.perf_counter() - start, 1)}


def _merge(parts: list[Path], out: Path) -> int:
    from picking.policies.hybrid_sac.replay import ReplayMemory

    memories = [ReplayMemory.load(p) for p in parts]
    total = sum(len(m) for m in memories)
    merged = ReplayMemory(capacity=max(total, 1), heightmap_shape=memories[0].shape)
    for m in memories:
        for name in ("rgb", "height", "next_rgb", "next_height", "next_mask", "primitive", "pixel", "params",
                     "reward", "done", "step", "episode", "effective"):
            getattr(merged, name)[merged.size:merged.size + len(m)] = getattr(m, name)[: len(m)]
        merged.size += len(m)
    merged.ptr = merged.size % merged.capacity
    merged.save(out)
    return total


def collect(config: CollectConfig, out: str | Path) -> dict:
    """Plays the episodes in ``config.workers`` processes and writes ``out``/replay.npz and collect.json."""
    if config.steps < 1:
        raise ValueError(f"steps must be >= 1, got {config.steps}")
    if config.workers < 1:
        raise ValueError(f"workers must be >= 1, got {config.workers}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a dataset folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{id(config):x}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ValueError(f"--out {out}: cannot write there ({e.strerror or e})") from None
    shares = [config.steps // config.workers + (w < config.steps % config.workers) for w in range(config.workers)]
    jobs = [(config, w, n, str(out / PART.format(worker=w))) for w, n in enumerate(shares) if n > 0]
    start = time.perf_counter()
    parts = [Path(j[3]) for j in jobs]
    previous = signal.getsignal(signal.SIGTERM)
    with contextlib.suppress(ValueError):  # not the main thread: leave signals alone
        signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if len(jobs) == 1:
            reports = [_play(*jobs[0])]
        else:
            pool = multiprocessing.get_context("spawn").Pool(len(jobs), _ignore_interrupts)
            try:
                reports = pool.starmap(_play, jobs)
                pool.close()
            finally:
                pool.terminate()  # on an interrupt too: no worker goes on to write its part later
                pool.join()
        stored = _merge(parts, out / "replay.npz")
    finally:
        with contextlib.suppress(ValueError):
            signal.signal(signal.SIGTERM, previous)
        for p in parts:
            with contextlib.suppress(OSError):
                p.unlink()
    summary = {"config": dataclasses.asdict(config), "workers": reports, "stored": stored,
               "steps": sum(r["steps"] for r in reports), "rejected": sum(r["rejected"] for r in reports),
               "wall_s": round(time.perf_counter() - start, 1), "replay": str(out / "replay.npz")}
    atomic.write_text(out / "collect.json", json.dumps(summary, indent=2))
    return summary
