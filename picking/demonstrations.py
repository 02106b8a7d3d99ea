"""Demonstrations (ours): the change-detection heuristic's episodes, played before training by
:mod:`picking.collect` (no learner in the loop, every core busy with the simulator) and kept for the whole run
in the learner's demonstration memory, beside its online replay (RLPD, Ball et al. 2023; DQfD keeps them the
same way). Each mini-batch draws ``TrainConfig.demo_share`` of its rows from them, and
``TrainConfig.pretrain_updates`` updates run on them alone before the first online step: the critics learn
the outcomes of the heuristic's actions, and with ``policy.bc_weight`` the grasp actor is pulled toward its
successful grasps.

The dataset is ``OUT/demonstrations/`` (``demo_steps`` env steps, collected once; a resumed run finds it and
collects nothing, and one stopped while collecting goes on after the chunks it finished, picking.collect, its
time so far counted from ``OUT/wall.json``) or a folder of ``picking-cli collect`` given as ``demonstrations``.
Its episodes come from their own seed stream, never the online workers' nor an evaluation's
(picking.episode.training_episode_seed).
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from pathlib import Path

from picking import atomic

DATASET = "demonstrations"  # the run folder's dataset folder
WALL = "wall.json"  # the run's wall time while it collects: its first checkpoint comes after the collection
WALL_NOTE_EVERY_S = 30.0  # seconds between those notes (a stop loses at most this much of the count)


class DemonstrationError(ValueError):
    """A demonstration dataset that cannot be used, said in one line naming it."""


def dataset_paths(config, out: Path, progress: bool = False) -> list[Path] | None:
    """The replay.npz files of the run's demonstrations (``demonstrations``: one or more dataset folders,
    comma-separated), collected first when ``demo_steps`` asks for them and the run folder has none yet; None
    when the run has no demonstrations."""
    if config.demonstrations:
        replays = []
        for name in (n.strip() for n in config.demonstrations.split(",")):
            path = Path(name)
            replay = path / "replay.npz" if path.is_dir() else path
            if not replay.is_file():
                raise DemonstrationError(f"demonstrations {name}: no replay.npz there "
                                         "(write one with picking-cli collect --out DIR)")
            replays.append(replay)
        return replays
    if not config.demo_steps:
        return None
    folder = Path(out) / DATASET
    replay = folder / "replay.npz"
    if not replay.is_file():
        from picking.collect import CollectConfig, collect
        from picking.episode import DEMONSTRATION_STREAM

        collect(CollectConfig(scene=config.scene, steps=config.demo_steps, workers=config.demo_workers,
                              seed=config.seed + DEMONSTRATION_STREAM, noise=config.heuristic_noise,
                              random_yaw_share=config.heuristic_random_yaw), folder, show_progress=progress)
    return [replay]


@contextlib.contextmanager
def _wall_noted(out: Path, t_start: float):
    """Writes the run's wall time into ``out``/wall.json every WALL_NOTE_EVERY_S seconds inside the block, so that a
    run stopped while it collects still counts that time against ``max_minutes`` when it resumes (the
    collection's finished chunks stay; a checkpoint would only come after them)."""
    stop = threading.Event()

    def note() -> None:
        while not stop.wait(WALL_NOTE_EVERY_S):
            atomic.write_text(out / WALL, json.dumps({"wall_s": round(time.monotonic() - t_start, 1)}))

    thread = threading.Thread(target=note, name="wall-time note", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def noted_wall_s(out: Path) -> float:
    """The wall time a run folder's collection noted (0.0 when it has none or it cannot be read)."""
    try:
        return float(json.loads((Path(out) / WALL).read_text())["wall_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0.0


def load(learner, replays: list[Path], share: float) -> int:
    """Gives the learner the demonstrations in ``replays`` (one memory, their episodes kept apart); returns how
    many transitions they hold."""
    from picking.policies.hybrid_sac.replay import ReplayMemory

    if not hasattr(learner, "add_demonstrations"):
        raise DemonstrationError(f"--algo {learner.algo} does not learn from demonstrations "
                                 "(demo_steps and demonstrations are for hybrid_sac)")
    memories = []
    for replay in replays:
        try:
            memory = ReplayMemory.load(replay)
        except (OSError, ValueError, KeyError) as e:
            raise DemonstrationError(f"demonstrations {replay}: not a replay memory of picking-cli collect "
                                     f"({type(e).__name__}: {str(e)[:200]})") from None
        if memory.shape != learner.replay.shape:
            raise DemonstrationError(f"demonstrations {replay}: heightmaps {memory.shape}, the learner's are "
                                     f"{learner.replay.shape}")
        memories.append(memory)
    memory = memories[0] if len(memories) == 1 else ReplayMemory.concatenate(memories)
    learner.add_demonstrations(memory, share)
    return len(memory)


def played_steps(replays: list[Path]) -> int:
    """The env steps the heuristic played to collect ``replays`` (their collect.json; a replay without one
    counts 0): rejected actions are steps too, though they are not stored."""
    steps = 0
    for replay in replays:
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            steps += int(json.loads((Path(replay).parent / "collect.json").read_text())["steps"])
    return steps


def prepare(trainer, t_start: float) -> None:
    """For :meth:`picking.training.Trainer.train`: collects the demonstrations if the run asks for them and has
    none yet, gives them to the learner, then runs the pretraining updates still due (a resume goes on where
    its checkpoint left them). Both count in the run's wall time (``t_start``). DemonstrationError for a
    dataset that cannot be used."""
    cfg = trainer.config
    with _wall_noted(trainer.out, t_start):
        replays = dataset_paths(cfg, trainer.out, trainer.progress)
    if replays is None:
        return
    trainer.demo_transitions = load(trainer.learner, replays, cfg.demo_share)
    trainer.demo_env_steps = played_steps(replays)
    trainer.wall_s = time.monotonic() - t_start
    if trainer.pretrain_done >= cfg.pretrain_updates or trainer.out_of_time():
        return
    bar = None
    if trainer.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.pretrain_updates, initial=trainer.pretrain_done, unit="update", dynamic_ncols=True,
                   desc=f"pretrain on {trainer.demo_transitions} demonstrations")
    last_checkpoint = time.monotonic()
    losses: dict[str, float] = {}
    while trainer.pretrain_done < cfg.pretrain_updates and not trainer.out_of_time():
        losses = trainer.learner.update() or losses
        trainer.pretrain_done += 1
        trainer.wall_s = time.monotonic() - t_start
        if bar is not None:
            bar.update(1)
        if time.monotonic() - last_checkpoint > cfg.checkpoint_every_s:
            trainer.checkpoint()
            last_checkpoint = time.monotonic()
    if bar is not None:
        bar.close()
    with open(trainer.out / "metrics.jsonl", "a") as metrics_file:
        trainer._log(losses, metrics_file)
    trainer.checkpoint()
