"""A fixed dataset of heuristic transitions, collected once by env workers, for offline benchmarks.

``picking-cli collect --out DIR --steps N --workers K`` plays episodes of a scene with the change-detection
heuristic alone (no learner), a share of its grasps given a uniformly random yaw (``random_yaw_share``,
ours) so the data hold aligned and misaligned grasps of the same objects, and writes DIR/replay.npz in
the hybrid SAC replay format: only actions that validation accepted (a rejected action never moved the
robot, so it says nothing about the scene), each with its episode number, the next state's object
pixels as its bootstrap mask, and for shifts whether they moved the objects. ``benchmarks/critic_fit.py``
fits critics on it, its episodes split into train and held out.

Every worker plays its own episode seeds (:func:`picking.episode.training_episode_seed`, never an evaluation
seed; the heuristic is reseeded with each) and writes its transitions in chunks of about ``CHUNK_STEPS`` env
steps, each at an episode's end, atomically (``part-W-K.npz``, then ``part-W-K.json`` naming the arguments,
the episodes and counts so far). The chunks are merged in worker and chunk order, so a dataset depends only on
its arguments. An interrupted collection (Ctrl-C, SIGTERM: :class:`picking.interrupts.Terminated`) stops its workers; its
finished chunks stay, and the same command goes on after them (each worker from its next episode), so a stop
loses at most a chunk per worker. Chunks of other arguments are refused, not mixed in.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
import json
import multiprocessing
import signal
import time
from pathlib import Path

from picking import atomic
from picking.interrupts import sigterm_as_interrupt

PART = "part-{worker}-{chunk:04d}"  # + ".npz" (the transitions) and ".json" (written after it: the chunk is done)
CHUNK_STEPS = 500  # env steps per worker between chunks
_count = None  # called with the env steps a worker plays (set in each worker process; None: not counted)


@dataclasses.dataclass
class CollectConfig:
    scene: str = "train"  # scene file or name
    steps: int = 2000  # env steps in all (each worker plays its share, then finishes its episode)
    workers: int = 2  # processes, one env each
    seed: int = 0  # episode seeds and the heuristic's draws
    noise: float = 0.3  # the heuristic's exploration noise (training's heuristic_noise)
    random_yaw_share: float = 0.5  # share of grasps with a uniformly random yaw (ours)
    object_margin_cells: int = 1  # the next state's object mask is grown by this for the bootstrap mask


def _count_into(count) -> None:
    """This process's workers call ``count(n)`` for the env steps they play (None: not counted)."""
    global _count
    _count = count


def _add(shared, n: int) -> None:
    with shared.get_lock():
        shared.value += n


def _start_worker(shared) -> None:
    """Pool workers leave Ctrl-C to the parent, which stops them (no traceback from each), and count their
    env steps in ``shared``, which the parent's progress bar reads."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _count_into(functools.partial(_add, shared))


def _chunks(out: Path, worker: int) -> list[dict]:
    """The finished chunks of ``worker`` in ``out``, in order (a chunk without its .json is not finished)."""
    found = []
    for k in itertools.count():
        info = out / (PART.format(worker=worker, chunk=k) + ".json")
        if not info.is_file():
            return found
        found.append(json.loads(info.read_text()))


def _play(config: CollectConfig, worker: int, steps: int, out: str) -> dict:
    import torch

    torch.set_num_threads(1)
    from picking.env import PickingEnv
    from picking.episode import training_episode_seed
    from picking.perception import bootstrap_masks
    from picking.policies.heuristic import HeuristicPolicy
    from picking.policies.hybrid_sac.replay import ReplayMemory

    folder, arguments = Path(out), dataclasses.asdict(config)
    done_chunks = _chunks(folder, worker)
    last = done_chunks[-1] if done_chunks else {"played": 0, "rejected": 0, "episodes": 0, "wall_s": 0.0}
    played, rejected, episodes = last["played"], last["rejected"], last["episodes"]
    stored = sum(c["stored"] for c in done_chunks)
    if _count is not None:
        _count(played)
    env = heuristic = None  # built only if there is something left to play
    start = time.perf_counter() - last["wall_s"]
    chunk = len(done_chunks)
    while played < steps:
        if env is None:
            env = PickingEnv(config.scene, mode="train")
            heuristic = HeuristicPolicy(env.validator, noise=config.noise, random_yaw_share=config.random_yaw_share)
        memory = ReplayMemory(capacity=min(CHUNK_STEPS, steps) + 400, heightmap_shape=env.reference.shape[-2:])
        chunk_start = played
        while played < steps and played - chunk_start < CHUNK_STEPS and len(memory) < memory.capacity:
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
                if _count is not None:
                    _count(1)
                obs, done = next_obs, terminated or truncated
                if len(memory) >= memory.capacity:
                    break
            episodes += 1
        name = PART.format(worker=worker, chunk=chunk)
        memory.save(folder / (name + ".npz"))
        atomic.write_text(folder / (name + ".json"), json.dumps({
            "arguments": arguments, "worker": worker, "chunk": chunk, "stored": len(memory), "played": played,
            "rejected": rejected, "episodes": episodes, "wall_s": round(time.perf_counter() - start, 1)}))
        chunk, stored = chunk + 1, stored + len(memory)
    return {"worker": worker, "steps": played, "stored": stored, "rejected": rejected,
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


def _refuse_other_chunks(config: CollectConfig, out: Path, workers: int) -> None:
    """ValueError when ``out`` holds chunks of a collection with other arguments, or of more workers."""
    arguments = dataclasses.asdict(config)
    for info in sorted(out.glob("part-*.json")):
        other = json.loads(info.read_text())
        if other.get("arguments") != arguments or other.get("worker", 0) >= workers:
            raise ValueError(f"--out {out} holds chunks of another collection ({info.name}: "
                             f"{other.get('arguments')}); remove its part-* files or choose another --out")


def collect(config: CollectConfig, out: str | Path, show_progress: bool = False) -> dict:
    """Plays the episodes in ``config.workers`` processes and writes ``out``/replay.npz and collect.json,
    going on after the chunks a stopped run of the same arguments left there; ``show_progress``: a progress
    bar of the env steps on stderr."""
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
    jobs = [(config, w, n, str(out)) for w, n in enumerate(shares) if n > 0]
    _refuse_other_chunks(config, out, len(jobs))
    with sigterm_as_interrupt():
        return _collect(config, out, jobs, show_progress)


def _collect(config: CollectConfig, out: Path, jobs: list, show_progress: bool) -> dict:
    start = time.perf_counter()
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(total=config.steps, unit="step", dynamic_ncols=True, desc="heuristic env steps")
    try:
        if len(jobs) == 1:  # in this process: the bar moves with each step
            _count_into(bar.update if bar is not None else None)
            try:
                reports = [_play(*jobs[0])]
            finally:
                _count_into(None)
        else:
            context = multiprocessing.get_context("spawn")
            shared = context.Value("q", 0)  # env steps played by the workers, for the bar
            pool = context.Pool(len(jobs), _start_worker, (shared,))
            try:
                pending = pool.starmap_async(_play, jobs)
                while not pending.ready():
                    pending.wait(1.0)
                    if bar is not None:
                        bar.update(shared.value - bar.n)
                reports = pending.get()
                pool.close()
            finally:
                pool.terminate()  # on an interrupt too: no worker goes on to write a chunk later
                pool.join()
        parts = [out / (PART.format(worker=w, chunk=c["chunk"]) + ".npz")
                 for _, w, _, _ in jobs for c in _chunks(out, w)]
        stored = _merge(parts, out / "replay.npz")
    finally:
        if bar is not None:
            bar.close()
    for p in out.glob("part-*"):  # merged into replay.npz
        with contextlib.suppress(OSError):
            p.unlink()
    summary = {"config": dataclasses.asdict(config), "workers": reports, "stored": stored,
               "steps": sum(r["steps"] for r in reports), "rejected": sum(r["rejected"] for r in reports),
               "wall_s": round(time.perf_counter() - start, 1), "replay": str(out / "replay.npz")}
    atomic.write_text(out / "collect.json", json.dumps(summary, indent=2))
    return summary
