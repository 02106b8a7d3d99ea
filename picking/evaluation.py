"""Evaluation over seeded episodes with the paper's four metrics (Feldman et al., ICRA 2022, Evaluation).

Who decided: every record has ``actions_by_source`` ({source: {executed, rejected, grasps, grasps_held}},
sources as in :data:`picking.primitives.SOURCES`), and :func:`metrics` sums them. ``executed`` and
``rejected`` split the actions (the robot moved, or validation refused); ``grasps`` are the grasp actions of
either kind and ``grasps_held`` those that held.

Metrics (pure functions of per-episode :class:`EpisodeRecord` s, all in percent):

* **clearance**: objects removed from the source bin over all episodes, pooled:
  ``100 * sum(cleared) / sum(objects)``.
* **completion**: episodes that empty the bin without 10 consecutive failed actions:
  ``100 * mean(completed)``. The env stops an episode at the 10th failure in a row (or at its action
  cap), so a record that ends that way is not complete even if later actions would have cleared the bin;
  :func:`record_from_steps` applies the same rule to a hand-written log.
* **grasp success**: mean over episodes of ``100 * successful_grasps / grasps``. An episode without any
  grasp attempt counts as 0 % (it did not grasp anything), so a policy cannot raise this metric by not
  grasping. A grasp that validation refused counts as an attempt that did not hold, here and per source.
* **action efficiency**: mean over *completed* episodes of ``100 * objects / actions`` (paper: "# objects
  in scenario / # actions before completion"; only completed scenes contribute). 0 when no episode
  completed.

:func:`evaluate` runs the episodes (seeds ``seed + i``) in worker processes ("spawn" context); each worker
builds its environment and policy once and runs many episodes. The env and the policy are reset with the
episode's seed, so results do not depend on how episodes are spread over workers. The scene and the policy
file are checked in the calling process before any worker starts; a worker that fails (it cannot build
its env or policy, an episode raises, or the process dies) ends the whole evaluation with an
:class:`EvaluationError` of one line.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from picking import atomic
from picking.episode import SOURCE_COUNTS, EpisodeTally
from picking.interrupts import sigterm_as_interrupt
from picking.provenance import code_version, policy_digest

METRICS = ("clearance", "completion", "grasp_success", "action_efficiency")
METRIC_LABELS = {"clearance": "Clearance", "completion": "Completion", "grasp_success": "Grasp success",
                 "action_efficiency": "Action efficiency"}


@dataclasses.dataclass
class EpisodeRecord:
    """What one episode did. ``truncated_reason`` is None for an episode that ended by emptying the bin,
    else ``"consecutive_failures"`` or ``"action_cap"``."""

    seed: int
    objects: int  # objects in the source bin at the start
    cleared: int  # objects no longer in the source bin at the end
    actions: int
    grasps: int
    successful_grasps: int
    shifts: int
    completed: bool  # the bin was emptied (before 10 failures in a row and the action cap)
    truncated_reason: str | None = None
    wall_s: float = 0.0
    scripted: int = 0  # actions of source "heuristic" (a learned policy's handoffs; all of the heuristic's)
    rejected: int = 0  # actions validation refused (the robot did not move)
    scripted_rejected: int = 0  # of those, the heuristic's (when nothing feasible was found, e.g. in a corner)
    actions_by_source: dict = dataclasses.field(default_factory=dict)  # {source: {executed, rejected, grasps, grasps_held}}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeRecord:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


# ---------------------------------------------------------------------- metrics
def is_completed(record: EpisodeRecord) -> bool:
    """Completed: flagged so, bin empty, and not cut off by the failure rule or the action cap."""
    return bool(record.completed) and record.truncated_reason is None and record.cleared >= record.objects


def clearance(records: Sequence[EpisodeRecord]) -> float:
    total = sum(r.objects for r in records)
    return 100.0 * sum(min(r.cleared, r.objects) for r in records) / total if total else 0.0


def completion(records: Sequence[EpisodeRecord]) -> float:
    return 100.0 * float(np.mean([is_completed(r) for r in records])) if records else 0.0


def grasp_success(records: Sequence[EpisodeRecord]) -> float:
    """Mean per-episode grasp success; episodes with no grasp attempt count as 0 %."""
    if not records:
        return 0.0
    return 100.0 * float(np.mean([r.successful_grasps / r.grasps if r.grasps else 0.0 for r in records]))


def action_efficiency(records: Sequence[EpisodeRecord]) -> float:
    """Mean over completed episodes of objects / actions; 0 when no episode completed."""
    done = [r for r in records if is_completed(r) and r.actions > 0]
    return 100.0 * float(np.mean([r.objects / r.actions for r in done])) if done else 0.0


def metrics(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """The four paper metrics (percent) plus a few counts."""
    records = list(records)
    out = {
        "clearance": clearance(records),
        "completion": completion(records),
        "grasp_success": grasp_success(records),
        "action_efficiency": action_efficiency(records),
        "episodes": len(records),
        "completed_episodes": sum(is_completed(r) for r in records),
        "objects": sum(r.objects for r in records),
        "cleared": sum(min(r.cleared, r.objects) for r in records),
        "actions": sum(r.actions for r in records),
        "grasps": sum(r.grasps for r in records),
        "successful_grasps": sum(r.successful_grasps for r in records),
        "shifts": sum(r.shifts for r in records),
        "scripted": sum(r.scripted for r in records),
        "rejected": sum(r.rejected for r in records),
        "scripted_rejected": sum(r.scripted_rejected for r in records),
        "actions_by_source": sum_by_source(r.actions_by_source for r in records),
        "mean_wall_s": float(np.mean([r.wall_s for r in records])) if records else 0.0,
    }
    return out


def sum_by_source(tallies: Iterable[dict[str, dict[str, int]]]) -> dict[str, dict[str, int]]:
    """The sum of ``actions_by_source`` tallies, sources in sorted order."""
    total: dict[str, dict[str, int]] = {}
    for tally in tallies:
        for source, counts in tally.items():
            into = total.setdefault(source, dict.fromkeys(SOURCE_COUNTS, 0))
            for key in SOURCE_COUNTS:
                into[key] += int(counts.get(key, 0))
    return dict(sorted(total.items()))


def record_from_steps(seed: int, objects: int, steps: Iterable[dict[str, Any]],
                      max_consecutive_failures: int = 10, action_cap: int | None = None,
                      wall_s: float = 0.0) -> EpisodeRecord:
    """An episode record from a per-action log, applying the env's stopping rules.

    Each step is a dict with ``primitive`` ("grasp"/"shift" or a Primitive), ``success`` (the grasp held an
    object) and optionally ``effective`` (the shift moved something), ``failed`` (overrides the rule
    "failed = not (success or effective)") and ``objects_left`` (else each successful grasp clears one
    object), optionally ``source`` (who chose it, default "actor": counted in ``actions_by_source``; a
    ``heuristic`` step counts as ``scripted``) and
    ``feasible`` (False: validation refused it, counted as ``rejected``). The log is
    cut at the step where the bin is empty, at the ``max_consecutive_failures``-th failure in a row, or at
    ``action_cap`` actions (default: no cap), like :class:`~picking.env.PickingEnv`.
    """
    tally = EpisodeTally(int(seed), int(objects), max_consecutive_failures, action_cap)
    for step in steps:
        if tally.terminated or tally.truncated:
            break
        prim = step.get("primitive", "grasp")
        name = prim.lower() if isinstance(prim, str) else getattr(prim, "name", str(prim)).lower()
        tally.record(name, bool(step.get("success", False)), bool(step.get("effective", False)),
                     failed=step.get("failed"), objects_left=step.get("objects_left"),
                     source=step.get("source", "actor"), feasible=step.get("feasible", True))
    return record_from_tally(tally, wall_s)


def record_from_tally(tally: EpisodeTally, wall_s: float = 0.0) -> EpisodeRecord:
    """The record of an episode its tally counted (the heuristic's and the refused actions from its sources)."""
    by_source = dict(sorted(tally.by_source.items()))
    heuristic = by_source.get("heuristic", dict.fromkeys(SOURCE_COUNTS, 0))
    return EpisodeRecord(seed=tally.seed, objects=tally.objects, cleared=tally.objects - tally.objects_left,
                         actions=tally.actions, grasps=tally.grasps, successful_grasps=tally.successful_grasps,
                         shifts=tally.shifts, completed=tally.terminated, truncated_reason=tally.truncated_reason,
                         wall_s=float(wall_s), scripted=heuristic["executed"] + heuristic["rejected"],
                         rejected=sum(c["rejected"] for c in by_source.values()),
                         scripted_rejected=heuristic["rejected"], actions_by_source=by_source)


# ---------------------------------------------------------------------- running episodes
def run_episode(env, policy, seed: int, grasp_only: bool = False) -> EpisodeRecord:
    """One episode of ``policy`` in ``env`` from ``env.reset(seed)`` (the policy is reset with the seed too)."""
    start = time.perf_counter()
    obs, info = env.reset(seed)
    policy.reset(seed)
    terminated = truncated = int(info["objects_left"]) == 0
    while not (terminated or truncated):
        action = policy.act(obs, step=env.tally.actions, grasp_only=grasp_only)
        obs, _, terminated, truncated, info = env.step(action)
    return record_from_tally(env.tally, wall_s=time.perf_counter() - start)  # the env's own count


class EvaluationError(RuntimeError):
    """A worker failed; the message (one line) says which and why."""


def _one_line(exc: BaseException, limit: int = 500) -> str:
    text = " ".join(f"{type(exc).__name__}: {exc}".split()) if not isinstance(exc, ValueError) \
        else " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


# Per-process state of a worker (spawn context: each worker imports this module afresh).
_WORKER: dict[str, Any] = {}


def _limit_threads(threads: int) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    if "torch" in sys.modules:
        import torch

        torch.set_num_threads(threads)


def _worker_init(scene: str, policy_spec: str, seed: int, threads: int, decisions: str = "shipped",
                 overrides: dict | None = None) -> None:
    # An initializer that raises makes the pool useless (multiprocessing.Pool even restarts it forever):
    # keep the error and report it with the first task instead.
    try:
        _limit_threads(threads)
        from picking.env import PickingEnv
        from picking.policies import make_policy

        env = PickingEnv(scene, mode="train")
        _WORKER["env"] = env
        _WORKER["policy"] = make_policy(policy_spec, env, seed=seed, warm_up=True, decisions=decisions,
                                        overrides=overrides)
    except Exception as exc:
        _WORKER["error"] = f"a worker could not start: {_one_line(exc)}"


def _worker_run(task: tuple[int, bool]) -> dict[str, Any]:
    seed, grasp_only = task
    if "error" in _WORKER:
        raise EvaluationError(_WORKER["error"])
    try:
        return run_episode(_WORKER["env"], _WORKER["policy"], seed, grasp_only).to_dict()
    except Exception as exc:  # a plain, picklable one-liner for the parent
        raise EvaluationError(f"episode seed {seed} failed in a worker: {_one_line(exc)}") from None


def _run_in_workers(tasks, workers: int, initargs: tuple, collect) -> None:
    """Runs ``tasks`` in ``workers`` spawn processes, calling ``collect`` with each record as it arrives.
    The first failure (a task's EvaluationError, or a worker process that died) stops every worker."""
    import concurrent.futures as cf
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init, initargs=initargs)
    ok = False
    try:
        futures = [pool.submit(_worker_run, task) for task in tasks]
        for future in cf.as_completed(futures):
            try:
                data = future.result()
            except BrokenProcessPool:
                raise EvaluationError("a worker process died (killed, or out of memory?); "
                                      "the evaluation is incomplete") from None
            collect(EpisodeRecord.from_dict(data))
        ok = True
    finally:
        if not ok:  # do not wait for the other workers' episodes
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


class _ClusterWorker:
    """One evaluation worker on a Ray cluster (an actor, its own process): the env and the policy built once,
    from the scenario itself and the policy file's bytes, so neither needs to exist on the worker's node."""

    def __init__(self, scenario, policy_spec: str, policy_bytes: bytes | None, seed: int, decisions: str,
                 overrides: dict | None):
        if policy_bytes is None:
            _worker_init(scenario, policy_spec, seed, 1, decisions, overrides)
            return
        import tempfile
        with tempfile.TemporaryDirectory(prefix="picking-eval-") as folder:  # the policy is read at its build
            path = Path(folder) / Path(policy_spec).name
            path.write_bytes(policy_bytes)
            _worker_init(scenario, str(path), seed, 1, decisions, overrides)

    def run(self, task: tuple[int, bool]) -> dict[str, Any]:
        return _worker_run(task)


def _run_on_cluster(tasks, workers: int, address: str, scene: str, policy_spec: str, seed: int, decisions: str,
                    overrides: dict, collect) -> None:
    """Runs ``tasks`` on ``workers`` actors of the Ray cluster at ``address`` (one CPU each), calling
    ``collect`` with each record as it arrives; the first failure stops them all."""
    import ray
    from ray.util import ActorPool

    from picking import cluster
    from picking.policies import BUILTIN, resolve_policy_file
    from picking.scenario import load_scenario

    cluster.join(address)
    policy_bytes = None if policy_spec in BUILTIN else resolve_policy_file(policy_spec).read_bytes()
    remote = ray.remote(num_cpus=1)(_ClusterWorker)
    actors = [remote.remote(load_scenario(scene), policy_spec, policy_bytes, seed, decisions, overrides)
              for _ in range(workers)]
    try:
        for data in ActorPool(actors).map_unordered(lambda actor, task: actor.run.remote(task), tasks):
            collect(EpisodeRecord.from_dict(data))
    except ray.exceptions.RayTaskError as e:
        cause = e.cause if isinstance(getattr(e, "cause", None), EvaluationError) else None
        raise EvaluationError(str(cause) if cause else f"a cluster worker failed: {_one_line(e)}") from None
    except ray.exceptions.RayActorError as e:
        raise EvaluationError(f"a cluster worker died; the evaluation is incomplete ({_one_line(e)})") from None
    finally:
        for actor in actors:
            ray.kill(actor)


def _scene_name(scene: str) -> str:
    from picking.scenario import load_scenario

    return load_scenario(scene).name


def evaluate(scene: str, policy_spec: str, episodes: int = 10, seed: int = 0, grasp_only: bool = False,
             workers: int = 1, progress: bool = True, decisions: str = "shipped",
             overrides: dict | None = None, ray_address: str | None = None,
             resume: str | os.PathLike | None = None) -> dict[str, Any]:
    """Runs ``episodes`` episodes (seeds ``seed .. seed+episodes-1``) and returns the metrics.

    Returns a dict with the four metrics (percent), ``episodes``, ``scene``, ``scene_name``, ``policy``,
    ``policy_sha256`` (of the policy file; None for a built-in policy), ``decisions`` and
    ``policy_overrides`` (how the file decided, :func:`picking.policies.make_policy`), ``seed``, ``grasp_only``,
    ``workers``, ``wall_s``, ``code`` (:func:`code_version`), ``bf16`` (networks run on a bf16 copy of their
    weights on this machine, :func:`~picking.policies.numerics.bf16_supported`; a policy without networks too),
    ``summary`` (counts, see :func:`metrics`) and ``records`` (per-episode dicts,
    ordered by seed). ``workers > 1`` runs that many "spawn" processes, each building its own env and
    policy once; ``workers=1`` runs in this process. With ``ray_address`` the workers are actors of that Ray
    cluster instead (:mod:`picking.cluster`; the same records for the same seeds). With ``resume`` (a path)
    every finished episode is kept there (atomically) and a later call with the same path, scene, policy
    file, decisions, overrides and code version runs only the seeds it lacks; ``wall_s`` then sums the calls.
    """
    from tqdm import tqdm

    from picking.policies import check_policy
    from picking.policies.numerics import bf16_supported

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    workers = max(1, min(int(workers), episodes))
    scene, policy_spec = str(scene), str(policy_spec)
    scene_name = _scene_name(scene)  # a bad scene fails here, in this process, in one line
    overrides = dict(overrides or {})
    check_policy(policy_spec, decisions, overrides)  # as does a bad policy file or setting, before any work
    code = code_version()  # before the episodes: the workers import the code as it is now
    run_key = {"scene": scene, "policy_sha256": policy_digest(policy_spec), "decisions": decisions,
               "policy_overrides": overrides, "grasp_only": bool(grasp_only), "code": code}
    records, wall_before = _resumed(resume, run_key, range(seed, seed + episodes))
    done = {r.seed for r in records}
    tasks = [(seed + i, bool(grasp_only)) for i in range(episodes) if seed + i not in done]
    start = time.perf_counter()
    bar = tqdm(total=episodes, initial=len(records), desc="eval", unit="ep", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)

    def collect(record: EpisodeRecord) -> None:
        records.append(record)
        if resume is not None:
            atomic.write_text(resume, json.dumps({**run_key, "wall_s": wall_before + time.perf_counter() - start,
                                                  "records": [r.to_dict() for r in records]}))
        bar.update(1)
        bar.set_postfix(clearance=f"{clearance(records):.0f}%", grasp=f"{grasp_success(records):.0f}%",
                        completion=f"{completion(records):.0f}%")

    try:
        with sigterm_as_interrupt():  # kill: the workers stop with this process; resume keeps what finished
            if ray_address:
                _run_on_cluster(tasks, workers, ray_address, scene, policy_spec, seed, decisions, overrides, collect)
            elif workers == 1:
                from picking.env import PickingEnv
                from picking.policies import make_policy

                env = PickingEnv(scene, mode="train")
                policy = make_policy(policy_spec, env, seed=seed, warm_up=True, decisions=decisions, overrides=overrides)
                for s, g in tasks:
                    collect(run_episode(env, policy, s, g))
            else:
                threads = max(1, (os.cpu_count() or 1) // workers)
                _run_in_workers(tasks, workers, (scene, policy_spec, seed, threads, decisions, overrides), collect)
    finally:
        bar.close()
    records.sort(key=lambda r: r.seed)
    summary = metrics(records)
    return {
        **{k: summary[k] for k in METRICS},
        "episodes": len(records),
        "scene": scene,
        "scene_name": scene_name,
        "policy": policy_spec,
        "policy_sha256": policy_digest(policy_spec),
        "decisions": decisions,
        "policy_overrides": overrides,
        "seed": int(seed),
        "grasp_only": bool(grasp_only),
        "workers": workers, "ray_address": ray_address,
        "wall_s": wall_before + time.perf_counter() - start, "resumed_episodes": len(done),
        "code": code,
        "bf16": bf16_supported(),  # the machine's precision for networks (PICKING_BF16); fp32 can change episodes
        "summary": summary,
        "records": [r.to_dict() for r in records],
    }


def _resumed(path, run_key: dict, seeds: range) -> tuple[list[EpisodeRecord], float]:
    """The records (of ``seeds``) and wall time a resume file holds for this very run; none for another."""
    if path is None or not Path(path).is_file():
        return [], 0.0
    try:
        saved = json.loads(Path(path).read_text())
        kept, wall = list(saved["records"]), float(saved["wall_s"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"resume file {path}: not one that evaluate wrote ({type(e).__name__}: {e})") from None
    changed = [k for k in run_key if saved.get(k) != run_key[k]]
    if changed:
        print(f"eval: {path} was written by another run ({changed[0]}: {saved.get(changed[0])!r}, now "
              f"{run_key[changed[0]]!r}); starting over", file=sys.stderr)
        return [], 0.0
    return [EpisodeRecord.from_dict(r) for r in kept if r["seed"] in seeds], wall
