"""Training: environment workers as Ray actors beside one learner, with atomic checkpoints and resume.

Each round, every worker plays ``steps_per_round`` env steps with the latest weights (epsilon-greedy
between the change-detection heuristic and the policy, paper appendix) and sends back its transitions;
meanwhile the learner runs ``updates_per_step`` updates per collected step. Every
``checkpoint_every_s`` seconds the run folder gets, each written to a temporary file and renamed:

* ``replay.npz``      the replay memory
* ``checkpoint.pt``   networks, optimizers, alpha, RNG states, counters, worker episode seeds
* ``policy.pt``       the current policy, in the shipped format
* ``metrics.jsonl``   one line per round (appended) and ``metrics.rrd``, its rerun scalars

Running the same command again resumes from ``checkpoint.pt``; a SIGKILL loses at most the steps since it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch

from picking import atomic, demonstrations
from picking.typed_yaml import check_fields, spec
from picking.workers import EnvWorker, make_learner

CHECKPOINT_FORMAT = "picking.training"
LOCK_FILE = "train.lock"


class TrainingError(ValueError):
    """A run folder, checkpoint or replay memory that cannot be used; one line naming the file."""


def _lock(out: Path):
    """An exclusive lock on the run folder for this process's life (released when it exits), so a second
    trainer at the same ``--out`` is refused instead of interleaving its files with the first's."""
    import fcntl

    handle = open(out / LOCK_FILE, "a+")  # noqa: SIM115  (held open: the lock lasts as long as the trainer)
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise TrainingError(f"{out}: another picking-cli train is running in this run folder "
                            f"(it holds {out / LOCK_FILE}); wait for it or choose another --out") from None
    return handle


@dataclasses.dataclass
class TrainConfig:
    """Everything ``picking-cli train`` runs with; each field is a flag of the command (``--steps``), a key of
    a ``--config`` file and of ``--set`` (``policy.*`` are the algorithm's config fields)."""

    scene: str = spec("train", doc="training scene, a file or a name in scenes/ (train: 1-4 cubes and rods)")
    algo: str = spec("hybrid_sac", doc="the algorithm (picking/policies/registry.py)")
    steps: int = spec(2000, low=1, doc="total env steps to train for (a resume counts the steps already done; "
                                       "the shipped run: configs/final.yaml)")
    workers: int = spec(1, low=0, doc="env workers as Ray actors, about one core each (0: one in-process, no Ray)")
    steps_per_round: int = spec(4, low=1, doc="env steps each worker plays between weight syncs")
    updates_per_step: float = spec(1.0, low=0.0, doc="learner updates per collected env step")
    warmup_steps: int = spec(32, low=0, doc="env steps collected before the first update")
    checkpoint_every_s: float = spec(300.0, low=1.0, doc="wall seconds between checkpoints")
    heuristic_noise: float = spec(0.3, low=0.0, high=1.0, doc="randomness of the heuristic's exploration actions")
    heuristic_random_yaw: float = spec(0.3, low=0.0, high=1.0,
                                       doc="share of the heuristic's exploration grasps with a uniformly random yaw "
                                           "(ours: yaw contrast in the data; 0: always its principal-axis yaw)")
    store_rejected: bool = spec(False, doc="store actions that validation rejected as r = 0, s' = s transitions (an "
                                           "older choice; off: they never reach a replay memory, the paper's)")
    heuristic_fallback: bool = spec(True, doc="a learner action that validation rejects is replaced by the "
                                              "heuristic's (ours; it still counts in policy_rejected_100); off: the "
                                              "rejected action is stepped and the step is lost")
    seed: int = spec(0, low=0, doc="seeds the learner, the workers' episodes and the exploration draws")
    learner_threads: int = spec(1, low=1, doc="torch threads of the learner (it shares the machine with the env "
                                              "workers; 2 made an update 1.4x faster here)")
    policy: dict = dataclasses.field(default_factory=dict)  # fields of the algorithm's config to override, e.g.
    #                                                          {"alpha_lr": 1e-3} (HybridSACConfig, BerscheidConfig)
    ray_address: str | None = spec(None, doc="join this Ray cluster instead of starting a local Ray")
    batch_size: int | None = spec(None, low=1, doc="learner mini-batch (none: the algorithm's own, 16 as the paper)")
    max_minutes: float | None = spec(None, low=0.001, doc="wall-time budget of the whole run, resumes counted: past "
                                                          "it the workers finish their episodes and training stops")
    demo_steps: int = spec(0, low=0, doc="ours: env steps of the heuristic alone, collected first into "
                                         "OUT/demonstrations and kept beside the online replay (0: none, the "
                                         "paper; picking/demonstrations.py)")
    demo_workers: int = spec(2, low=1, doc="processes that collect the demonstrations (one env each)")
    demonstrations: str | None = spec(None, doc="ours: dataset folders of picking-cli collect, comma-separated, to "
                                                "use as the demonstrations instead of collecting demo_steps")
    demo_share: float = spec(0.5, low=0.0, high=1.0, doc="share of each mini-batch drawn from the demonstrations "
                                                         "once the online replay holds a batch")
    pretrain_updates: int = spec(0, low=0, doc="learner updates on the demonstrations alone before the first "
                                               "env step")

    def __post_init__(self) -> None:
        check_fields(self)  # the rules declared with the fields (spec)


LOCAL_RAY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": Ray's node address is the loopback one


def init_local_ray(num_cpus: int) -> None:
    """Starts a local Ray whose servers listen on 127.0.0.1 only. Ray turns a node address of 127.0.0.1
    passed to ray.init into the machine's reachable address, and then its gRPC servers and agents listen on
    all interfaces; with LOCAL_RAY_ENV=0, read when ray is first imported and inherited by its processes, the
    node's address is the loopback one and every server binds there. Raises when ray was imported earlier
    without it (the servers would listen on all interfaces)."""
    os.environ.setdefault(LOCAL_RAY_ENV, "0")
    import ray

    if ray.util.get_node_ip_address() not in ("127.0.0.1", "::1"):
        raise TrainingError(f"a local Ray would listen on all interfaces: ray was imported before {LOCAL_RAY_ENV}=0 "
                            "was set; set it in the environment, or join a cluster with --ray-address")
    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, dashboard_host="127.0.0.1")


class Trainer:
    def __init__(self, config: TrainConfig, out: Path, progress: bool = True):
        self.config = config
        self.out = Path(out)
        if self.out.exists() and not self.out.is_dir():
            raise TrainingError(f"--out {self.out} is a file, not a run folder")
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self._lock = _lock(self.out)
        except OSError as exc:
            raise TrainingError(f"--out {self.out}: cannot write there ({exc.strerror or exc})") from None
        self.progress = progress
        from picking.scenario import load_scenario
        from picking.validation import Validator

        # The learner needs the cell's geometry (feasibility masks), not a simulator.
        self.learner = make_learner(config.algo, Validator(load_scenario(config.scene)), config.seed,
                                    config.batch_size, config.policy)
        self.env_steps = 0
        self.updates = 0
        self.episodes: list[dict] = []
        self.worker_states: list[dict | None] = [None] * max(config.workers, 1)
        self.grasp_window: deque = deque(maxlen=100)  # outcomes of the last 100 executed grasps
        self.policy_grasp_window: deque = deque(maxlen=100)  # ... that the learner chose (not the heuristic)
        self.policy_rejected_window: deque = deque(maxlen=100)  # the learner's last 100 actions: rejected?
        # The learner's last 100 grasp choices, held or not; a rejected one held nothing. Unlike
        # policy_grasp_window, it does not drop the grasps that validation refused, so a learner whose
        # choices mostly cannot run does not score on the few easy ones that can.
        self.policy_grasp_attempt_window: deque = deque(maxlen=100)
        self.rejected = 0  # actions validation rejected (never stored unless store_rejected)
        self.wall_s = 0.0
        self.pretrain_done = 0  # updates on the demonstrations alone (pretrain_updates)
        self.demo_transitions = 0  # transitions in the demonstration memory (picking/demonstrations.py)
        self.demo_env_steps = 0  # env steps the heuristic played for them (its rejected actions too)
        self._resume()

    # ---------------------------------------------------------------- checkpoints
    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.pt"

    def _resume(self) -> None:
        self.wall_s = demonstrations.noted_wall_s(self.out)  # a run stopped while collecting counts that time
        if not self.checkpoint_path.exists():
            self._write_config()
            return
        try:
            data = torch.load(self.checkpoint_path, map_location="cpu", weights_only=True)
        except Exception as exc:  # empty, truncated or not a torch file: never unpickled
            raise TrainingError(f"{self.checkpoint_path}: not a readable training checkpoint "
                                f"({type(exc).__name__}); move it away to start afresh") from None
        if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
            raise TrainingError(f"{self.checkpoint_path}: not a picking training checkpoint")
        if data.get("algo") != self.config.algo:
            raise TrainingError(f"{self.checkpoint_path}: trained with --algo {data.get('algo')}, not {self.config.algo}")
        replay = self.out / "replay.npz"
        if not replay.is_file():
            raise TrainingError(f"{replay}: missing; {self.checkpoint_path} needs the replay memory it was saved with")
        try:
            self.learner.load_state_dict(data["learner"])
            self.learner.load_replay(replay)
        except (KeyError, RuntimeError, TypeError) as exc:
            raise TrainingError(f"{self.checkpoint_path}: does not fit this learner ({type(exc).__name__}: "
                                f"{str(exc)[:200]})") from None
        except ValueError as exc:
            raise TrainingError(" ".join(str(exc).split())[:400]) from None
        self.env_steps, self.updates = int(data["env_steps"]), int(data["updates"])
        self.episodes = list(data["episodes"])
        self.wall_s = max(self.wall_s, float(data["wall_s"]))
        self.grasp_window.extend(data["grasp_window"])
        self.policy_grasp_window.extend(data.get("policy_grasp_window", []))  # absent in older checkpoints
        self.policy_rejected_window.extend(data.get("policy_rejected_window", []))
        self.policy_grasp_attempt_window.extend(data.get("policy_grasp_attempt_window", []))
        self.rejected = int(data.get("rejected", 0))
        self.pretrain_done = int(data.get("pretrain_updates", 0))
        saved = list(data["worker_states"])
        n = max(self.config.workers, 1)
        self.worker_states = (saved + [None] * n)[:n]
        self._write_config()  # a resume's own configuration (a larger budget or step count)

    def _write_config(self) -> None:
        """The configuration this command runs with, into the run folder."""
        atomic.write_text(self.out / "config.json", json.dumps(dataclasses.asdict(self.config), indent=2))

    def checkpoint(self) -> None:
        # Replay first: a checkpoint never points at a replay memory older than itself.
        self.learner.save_replay(self.out / "replay.npz")
        atomic.torch_save({
            "format": CHECKPOINT_FORMAT, "algo": self.config.algo, "learner": self.learner.state_dict(),
            "env_steps": self.env_steps, "updates": self.updates, "episodes": self.episodes,
            "wall_s": self.wall_s, "grasp_window": list(self.grasp_window),
            "policy_grasp_window": list(self.policy_grasp_window), "worker_states": self.worker_states,
            "policy_rejected_window": list(self.policy_rejected_window), "rejected": self.rejected,
            "policy_grasp_attempt_window": list(self.policy_grasp_attempt_window),
            "pretrain_updates": self.pretrain_done,
        }, self.checkpoint_path)
        self.write_metrics_recording()
        self.learner.export_policy(self.out / "policy.pt", {
            "algo": self.config.algo, "scene": self.config.scene, "env_steps": self.env_steps,
            "updates": self.updates, "wall_s": round(self.wall_s, 1)})

    # ---------------------------------------------------------------- loop
    def _workers(self):
        cfg = self.config
        if cfg.workers == 0:  # in-process and deterministic: the worker acts with the learner itself
            return [EnvWorker(cfg.scene, cfg.algo, 0, cfg.seed, cfg.heuristic_noise, self.learner,
                          cfg.heuristic_random_yaw, cfg.heuristic_fallback, cfg.policy)], False
        if not cfg.ray_address:
            os.environ.setdefault(LOCAL_RAY_ENV, "0")  # before the first import of ray, which reads it
        import ray

        if not ray.is_initialized():
            if cfg.ray_address:
                from picking import cluster

                try:
                    cluster.join(cfg.ray_address)  # the code travels to the cluster's workers
                except ValueError as e:
                    raise TrainingError(str(e)) from None
            else:
                init_local_ray(max(cfg.workers, 1) + 1)
        from picking.scenario import load_scenario

        scenario = load_scenario(cfg.scene)  # the scenario itself: a cluster's node may not have the file
        remote = ray.remote(num_cpus=1)(EnvWorker)
        return [remote.remote(scenario, cfg.algo, w, cfg.seed, cfg.heuristic_noise, None, cfg.heuristic_random_yaw,
                              cfg.heuristic_fallback, cfg.policy)
                for w in range(cfg.workers)], True

    def train(self) -> dict:
        cfg = self.config
        t_start = time.monotonic() - self.wall_s  # collecting demonstrations and pretraining count too
        try:
            demonstrations.prepare(self, t_start)
        except demonstrations.DemonstrationError as e:
            raise TrainingError(str(e)) from None
        workers, is_ray = self._workers()
        call = (lambda w, m, *a: getattr(w, m).remote(*a)) if is_ray else (lambda w, m, *a: getattr(w, m)(*a))
        get = lambda x: x
        if is_ray:
            import ray  # only Ray workers need it; _workers has set up its environment

            get = ray.get
        for w, state in zip(workers, self.worker_states):
            if state is not None:
                get(call(w, "set_state", state["episode"], state["rng"]))
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.steps, initial=min(self.env_steps, cfg.steps), unit="step", dynamic_ncols=True,
                       desc=f"online, after {self.demo_env_steps:,} demonstration steps" if self.demo_env_steps else None)
        metrics_file = open(self.out / "metrics.jsonl", "a")  # noqa: SIM115  (closed in the loop's finally)
        last_checkpoint = time.monotonic()
        try:
            # A resume past the wall-time budget plays nothing: fresh workers start at an episode's beginning.
            resumed_past_budget = self.out_of_time()
            while self.env_steps < cfg.steps and not resumed_past_budget:
                time_up = self.out_of_time()  # then this round finishes the workers' episodes and is the last
                n = 1 if not is_ray else cfg.steps_per_round
                n = max(1, min(n, (cfg.steps - self.env_steps) // len(workers)))
                last_round = time_up or self.env_steps + n * len(workers) >= cfg.steps
                # A checkpoint comes after a round that ended every worker's episode, so a resumed run
                # replays nothing: its memory and metrics equal an uninterrupted run's.
                checkpoint_due = time.monotonic() - last_checkpoint > cfg.checkpoint_every_s
                weights = self.learner.actor_weights() if is_ray and self.env_steps >= cfg.warmup_steps else None
                # A run ends at an episode boundary, so stopping and resuming replays nothing differently.
                pending = [call(w, "run", weights, n, self.env_steps, last_round or checkpoint_due) for w in workers]
                losses: dict[str, float] = {}
                if is_ray:  # the learner trains while the workers play
                    # Capped at one checkpoint interval: after --updates-per-step is raised on a resume, the
                    # catch-up spreads over rounds and checkpoints keep coming.
                    losses = self._updates(self._updates_due(self.env_steps + n * len(workers)),
                                           budget_s=cfg.checkpoint_every_s)
                results = get(pending)
                for w, result in enumerate(results):
                    self.worker_states[w] = result["state"]
                    for tr in result["transitions"]:
                        self.record(tr)
                        if not is_ray:  # in-process: updates interleave with steps, a pure function of the step
                            losses = self._updates(self._updates_due(self.env_steps)) or losses
                    self.episodes.extend(result["episodes"])
                self.wall_s = time.monotonic() - t_start
                line = self._log(losses, metrics_file)
                if bar is not None:
                    bar.update(max(0, min(self.env_steps, cfg.steps) - bar.n))
                    own = line["policy_grasp_success_100"]
                    rejected = line["policy_rejected_100"]
                    bar.set_postfix(grasp=f"{line['grasp_success_100']:.0f}%",
                                    policy=f"{own:.0f}%" if own is not None else "-",
                                    rejected=f"{rejected:.0f}%" if rejected is not None else "-",
                                    eps=f"{line['epsilon']:.2f}", demos=self.demo_transitions,
                                    episodes=len(self.episodes), updates=self.updates)
                if last_round:
                    break
                if checkpoint_due:
                    self.checkpoint()
                    last_checkpoint = time.monotonic()
        finally:
            metrics_file.close()
            if bar is not None:
                bar.close()
        self.checkpoint()
        self.release()
        return self.summary()

    def release(self) -> None:
        """Gives up the run folder's lock (at the end of :meth:`train`; a process's exit also does)."""
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def record(self, tr: dict) -> None:
        """One env step's transition: into the replay memory unless validation rejected it (such an action
        never moved the robot, and its cause, the arm or a wall, is not in the heightmap), and into the
        counters."""
        if tr["feasible"] or self.config.store_rejected:
            self.learner.add_transition(tr)
        self.rejected += not tr["feasible"]
        if tr.get("learner_rejected"):  # the learner's choice was rejected and the heuristic's ran instead
            self.policy_rejected_window.append(1.0)
        elif tr["source"] != "heuristic":
            self.policy_rejected_window.append(float(not tr["feasible"]))
        chose = tr.get("learner_primitive", None if tr["source"] == "heuristic" else tr["primitive"])
        if chose == 0:  # the learner chose a grasp: it held only if it ran (not replaced, not rejected) and held
            ran = tr["feasible"] and not tr.get("learner_rejected")
            self.policy_grasp_attempt_window.append(float(ran and tr["reward"] > 0.5))
        self.env_steps += 1
        if tr["primitive"] == 0 and tr["feasible"]:
            self.grasp_window.append(float(tr["reward"]))
            if tr["source"] != "heuristic":
                self.policy_grasp_window.append(float(tr["reward"]))

    def out_of_time(self) -> bool:
        """Whether the run's wall-time budget (``max_minutes``, all resumes together) is spent."""
        return self.config.max_minutes is not None and self.wall_s >= 60.0 * self.config.max_minutes

    def _updates_due(self, env_steps: int) -> int:
        """Updates to run now so that the total is updates_per_step x the steps past warm-up."""
        target = int(self.config.updates_per_step * max(0, env_steps - self.config.warmup_steps + 1))
        return max(0, target - self.updates)

    def _updates(self, n: int, budget_s: float | None = None) -> dict[str, float]:
        """Runs n learner updates, or fewer (at least one) once budget_s wall seconds are spent; the rest
        stay due."""
        out: dict[str, float] = {}
        deadline = None if budget_s is None else time.monotonic() + budget_s
        for i in range(n):
            if i and deadline is not None and time.monotonic() > deadline:
                break
            m = self.learner.update()
            if m:
                self.updates += 1
                out = m
        return out

    def _log(self, losses: dict, metrics_file) -> dict:
        recent = self.episodes[-20:]
        line = {
            "env_step": self.env_steps, "updates": self.updates, "episodes": len(self.episodes),
            "wall_s": round(self.wall_s, 1), "epsilon": self.learner.config.epsilon(self.env_steps),
            "grasp_success_100": 100.0 * float(np.mean(self.grasp_window)) if self.grasp_window else 0.0,
            # Epsilon-greedy mixes in the heuristic's grasps; this is the learned policy's own record.
            "policy_grasp_success_100": (100.0 * float(np.mean(self.policy_grasp_window))
                                         if self.policy_grasp_window else None),
            # ... over the learner's last 100 grasp choices, a rejected one counted as not held.
            "policy_grasp_attempts_held_100": (100.0 * float(np.mean(self.policy_grasp_attempt_window))
                                               if self.policy_grasp_attempt_window else None),
            # Share of the learner's last 100 actions that validation rejected (they never moved the robot).
            "policy_rejected_100": (100.0 * float(np.mean(self.policy_rejected_window))
                                    if self.policy_rejected_window else None),
            "rejected": self.rejected, "demonstrations": self.demo_transitions, "pretrain_updates": self.pretrain_done,
            "clearance_20": 100.0 * sum(e["objects"] - e["objects_left"] for e in recent)
            / max(sum(e["objects"] for e in recent), 1),
            **{k: v for k, v in losses.items() if "/" not in k or k.startswith(("critic_loss", "actor_loss", "alpha/"))},
        }
        metrics_file.write(json.dumps(line) + "\n")
        metrics_file.flush()
        return line

    def write_metrics_recording(self) -> None:
        """``metrics.rrd``: the rerun scalars of every line of ``metrics.jsonl``, rebuilt at each checkpoint
        and renamed into place, so a killed run leaves the last checkpoint's file, complete and verifiable
        (a stream into the file would end mid-record)."""
        try:
            import rerun as rr
        except ImportError:
            return
        path = self.out / "metrics.rrd"
        tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
        rec = rr.RecordingStream("picking_train", recording_id=f"train-{self.out.name}")
        rec.save(str(tmp))
        lines = (self.out / "metrics.jsonl").read_text().splitlines() if (self.out / "metrics.jsonl").exists() else []
        for text in lines:
            line = json.loads(text)
            rec.set_time("env_step", sequence=int(line["env_step"]))
            for key, value in line.items():
                if isinstance(value, (int, float)) and not isinstance(value, bool) and (
                        key in ("grasp_success_100", "policy_grasp_success_100", "policy_rejected_100",
                                "clearance_20", "epsilon") or key.startswith(("critic_loss", "actor_loss"))):
                    rec.log(f"train/{key}", rr.Scalars(float(value)))
        rec.flush(timeout_sec=30.0)
        rec.disconnect()
        for _ in range(100):  # the file sink finishes on its own thread
            if tmp.exists():
                break
            time.sleep(0.05)
        if tmp.exists():
            os.replace(tmp, path)

    def summary(self) -> dict:
        done = self.episodes
        return {
            "algo": self.config.algo, "scene": self.config.scene, "env_steps": self.env_steps,
            "updates": self.updates, "episodes": len(done), "wall_s": round(self.wall_s, 1),
            "demonstrations": self.demo_transitions, "demonstration_env_steps": self.demo_env_steps,
            "pretrain_updates": self.pretrain_done,
            "grasp_success_last_100": round(100.0 * float(np.mean(self.grasp_window)), 1) if self.grasp_window else None,
            "policy": str(self.out / "policy.pt"),
        }
