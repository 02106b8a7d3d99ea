"""`picking-cli run`: one bin session (capture -> heightmap -> policy -> validation -> execution -> place in
the second bin, until the source bin is empty or the session is truncated), recorded with rerun.

One line per action on the terminal; ``--json`` prints a summary object at the end (the per-action
lines then go to stderr). Without ``--record`` the recording goes to ``runs/sessions/session-<seed>.rrd``.
Ctrl-C and SIGTERM stop the session and finish the recording (exit status 130 / 143); a run that fails
before its session starts leaves an earlier recording at the same path as it was.

A scene with a ``hardware:`` section runs on the real cell (docs/hardware.md): ``--dry-run`` perceives,
decides and validates one action and records the plan without commanding any motion; ``--step`` asks
before each action. A safety stop (the arm held) or a refused first motion ends the session (exit status 3).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import time
from pathlib import Path

from .arguments import add_decision_arguments, decision_overrides, non_negative_int

DEFAULT_RECORD_DIR = Path("runs/sessions")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="random", help="scene file or name in scenes/ (default: random)")
    p.add_argument("--policy", default=None,
                   help="heuristic, random, a policy file, or a shipped policy by name (default: the shipped "
                        "models/policies/default.pt if it exists, else heuristic)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="episode seed (default: 0)")
    add_decision_arguments(p)
    p.add_argument("--record", metavar="FILE.rrd", default=None,
                   help=f"recording file (default: {DEFAULT_RECORD_DIR}/session-<seed>.rrd)")
    p.add_argument("--no-record", action="store_true", help="do not write a recording file")
    viewer = p.add_mutually_exclusive_group()
    viewer.add_argument("--spawn", action="store_true", help="also stream to a newly spawned native viewer")
    viewer.add_argument("--connect", metavar="ADDR", default=None,
                        help="also stream to a running viewer (host:port or rerun+http://host:port/proxy)")
    p.add_argument("--json", action="store_true", help="print a JSON summary at the end")
    p.add_argument("--max-actions", type=non_negative_int, default=None, metavar="N",
                   help="stop after N actions (default: the scene's episode limits only)")
    p.add_argument("--teleport", action="store_true",
                   help="skip free-space travel (set the arm at each pre-pose); faster, less to watch")
    p.add_argument("--dry-run", action="store_true",
                   help="hardware scenes: perceive, decide, validate and record the plan; command no motion")
    p.add_argument("--step", action="store_true", help="hardware scenes: ask before each action")
    p.add_argument("--reference", metavar="FILE.npy", default=None,
                   help="hardware scenes: the empty source bin's heightmap (4, 60, 80) for the object mask "
                        "(default: the simulated empty bin; a dry run with --save-reference records one)")
    p.add_argument("--record-camera", metavar="DIR", default=None,
                   help="hardware scenes: keep every frame the D415 sends in the new folder DIR, for "
                   "hardware.camera.replay")
    p.add_argument("--save-reference", metavar="FILE.npy", default=None,
                   help="hardware scenes, with --dry-run: save the captured heightmap (capture the empty bin)")


def _resolve_policy(spec: str | None, err) -> str:
    from picking.policies import DEFAULT_POLICY

    if spec is not None:
        return spec
    if DEFAULT_POLICY.is_file():
        return str(DEFAULT_POLICY)
    print(f"picking-cli run: no trained policy at {DEFAULT_POLICY} (train one with `picking-cli train`); "
          "falling back to the heuristic policy", file=err)
    return "heuristic"


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: the session stops and its recording is finished."""


def _on_sigterm(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: a second one must not cut the recording short
    raise _Terminated()


def main(args: argparse.Namespace) -> int:
    previous = None
    with contextlib.suppress(ValueError):  # not the main thread: leave signals alone
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _main(args)
    except KeyboardInterrupt as e:  # before the session started (building the cell, loading the policy)
        print(f"picking-cli run: interrupted ({'SIGTERM' if isinstance(e, _Terminated) else 'SIGINT'})",
              file=sys.stderr)
        return 143 if isinstance(e, _Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class _UsageError(Exception):
    """A problem with the command line, said in one line before anything runs (exit status 2)."""


def _main(args: argparse.Namespace) -> int:
    from picking.recording import SessionRecorder

    t_start = time.perf_counter()
    out = sys.stderr if args.json else sys.stdout  # keep stdout pure JSON with --json
    try:
        scenario, policy_spec, overrides, record = _check_arguments(args)
    except _UsageError as e:
        print(f"picking-cli run: {e}", file=sys.stderr)
        return 2

    # The recording is opened only once the session can start (the policy loaded): a failed run must not
    # replace the recording of an earlier one at the same path.
    recorder = None

    def observer(station):
        if recorder is not None:
            recorder.on_tick(station)

    env = _open_env(args, scenario, observer, out)
    if isinstance(env, int):
        return env
    recorded = record is not None or args.spawn or args.connect is not None
    try:
        policy = _load_policy(args, env, policy_spec, overrides, recorded)
    except _UsageError as e:
        print(f"picking-cli run: {e}", file=sys.stderr)
        return 2
    policy_name = getattr(policy, "name", str(policy_spec))
    if recorded:
        recorder = SessionRecorder(record, spawn=args.spawn, connect=args.connect,
                                   recording_name=f"{scenario.name or Path(scenario.source).stem} seed {args.seed}")
    session = _Session()
    try:
        try:
            _run_actions(args, env, policy, policy_name, recorder, session, scenario, record, out)
        except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: stop here and finish the recording
            if not session.began:
                raise
            session.interrupted = e
        except _hardware_stops(scenario) as e:  # the arm held, a refused pose or motion, the operator's stop
            session.stopped = e
            print(f"picking-cli run: session stopped: {type(e).__name__}: {e}", file=sys.stderr)
            if recorder and session.began:
                recorder.log_event(f"session stopped: {type(e).__name__}: {e}")
        summary = _summary(args, scenario, policy_name, session, env, overrides, record, t_start)
        if recorder:
            recorder.end_session(summary)
    finally:
        if scenario.hardware is not None:
            env.station.close()  # the arm ends held, whatever happened
        if recorder:
            if session.began:
                recorder.close()
            else:
                recorder.discard()
    return _report(args, summary, session, record, t_start, out)


def _check_arguments(args):
    """(scenario, policy spec, decision overrides, recording path or None); _UsageError for what is wrong."""
    from picking.recording import check_record_path
    from picking.scenario import load_scenario

    scenario = load_scenario(args.scene)
    problem = _hardware_arguments_problem(args, scenario)
    if problem:
        raise _UsageError(problem)
    policy_spec = _resolve_policy(args.policy, sys.stderr)
    try:
        overrides = decision_overrides(args.policy_set)
    except ValueError as e:
        raise _UsageError(str(e)) from None
    record = None if args.no_record else Path(args.record or DEFAULT_RECORD_DIR / f"session-{args.seed}.rrd")
    if record is None and not (args.spawn or args.connect):
        print("picking-cli run: --no-record without --spawn or --connect: nothing will be recorded", file=sys.stderr)
    if record is not None:
        try:
            check_record_path(record)
        except ValueError as e:
            raise _UsageError(str(e)) from None
    return scenario, policy_spec, overrides, record


def _open_env(args, scenario, observer, out):
    """The simulated cell, or the real one behind the same interface; an exit status if it cannot start."""
    from picking.env import PickingEnv

    if scenario.hardware is None:
        return PickingEnv(scenario, mode="session", teleport=args.teleport, observer=observer)
    from picking.hardware.safety import SafetyStop

    try:
        return _hardware_session(args, scenario, observer, out)
    except (SafetyStop, RuntimeError, OSError, ValueError, ImportError) as e:  # ImportError: a missing library
        print(f"picking-cli run: cannot start the real cell: {e}", file=sys.stderr)
        return 3


def _load_policy(args, env, policy_spec: str, overrides: dict, recorded: bool):
    from picking.policies import make_policy

    try:
        policy = make_policy(policy_spec, env, seed=args.seed, warm_up=True, decisions=args.decisions,
                             overrides=overrides)
    except (FileNotFoundError, ValueError) as e:
        raise _UsageError(str(e)) from None
    if recorded and hasattr(policy, "full_maps"):
        policy.full_maps = True  # a policy that runs its heads only where it ranks: whole Q-maps to record
    return policy


class _Session:
    """What a session got to: whether it began, its actions, the last step's info and why it ended."""

    def __init__(self):
        self.began = False
        self.index = 0
        self.objects = 0
        self.step_info: dict = {}
        self.ended = "interrupted"
        self.interrupted: KeyboardInterrupt | None = None
        self.stopped: Exception | None = None


def _run_actions(args, env, policy, policy_name, recorder, session: _Session, scenario, record, out) -> None:
    """Reset, then decide, record and act until the bin is empty or the session is truncated."""
    obs, info = env.reset(args.seed)
    policy.reset(args.seed)
    if recorder:
        recorder.attach(env.station)
        recorder.begin_session(env, info, policy=policy_name, scene=scenario.source)
        session.began = True
    session.objects = int(info["objects"])
    print(f"session: scene {scenario.source}, seed {args.seed}, policy {policy_name}, {session.objects} objects"
          + (f", recording {record}" if record else ""), file=out, flush=True)
    session.step_info = {**info}
    terminated = session.objects == 0
    while not terminated and (args.max_actions is None or session.index < args.max_actions):
        obs, terminated, truncated = _one_action(env, policy, recorder, obs, session, out)
        if truncated:
            break
    if getattr(env, "dry_run", False):
        session.ended = "dry run: one decision validated and recorded; no motion was commanded"
    else:
        session.ended = env.tally.why_it_ended(args.max_actions)
    print(session.ended, file=out)


def _one_action(env, policy, recorder, obs, session: _Session, out):
    """One decision (recorded with what it saw and rejected), its execution and its line on the terminal."""
    from picking.recording import CandidateLog, feasibility_maps

    t0, index = time.perf_counter(), session.index
    with CandidateLog(env.validator) as candidates:
        action = policy.act(obs, step=index)
    q_maps = getattr(policy, "last_q_maps", None) or None
    if recorder:
        q_kind = "Q"
        if not q_maps:
            q_maps, q_kind = feasibility_maps(env, obs, action), "feasibility"
        recorder.log_decision(index, obs, action, q_maps=q_maps, rejected=candidates.rejected,
                              q_kind=q_kind, note=f"{action.source}: {action.why}" if action.why else "")
    obs, _, terminated, truncated, session.step_info = env.step(action)
    info = session.step_info
    outcome = recorder.log_outcome(index, action, info) if recorder else _outcome(action, info)
    q = f"{action.q_value:.3f}" if action.q_value is not None else "  n/a"
    valid = "ok" if info["feasible"] else f"rejected ({info['reason']})"
    why = f": {action.why}" if action.why else ""
    print(f"[{index:3d}] {action.describe():<58s} Q={q}  validation: {valid}  -> {outcome}  "
          f"({time.perf_counter() - t0:.1f} s)  [{action.source}{why}]", file=out, flush=True)
    session.index += 1
    return obs, terminated, truncated


def _report(args, summary: dict, session: _Session, record, t_start: float, out) -> int:
    """The session's last lines (and --json summary); its exit status."""
    summary["wall_s"] = round(time.perf_counter() - t_start, 2)
    if session.interrupted is not None:
        print(f"picking-cli run: interrupted ({summary['interrupted']}) after {session.index} actions",
              file=sys.stderr)
    print(f"cleared {summary['cleared']}/{session.objects} objects in {summary['actions']} actions "
          f"({summary['successful_grasps']}/{summary['grasps']} grasps, {summary['shifts']} shifts), "
          f"{summary['wall_s']} s", file=out)
    if record:
        print(f"recording: {record}  (open with: picking-cli view {record})", file=out)
    if args.json:
        print(json.dumps(summary, indent=2))
    if session.interrupted is not None:
        return 143 if isinstance(session.interrupted, _Terminated) else 130
    return 3 if session.stopped is not None else 0


def _hardware_arguments_problem(args, scenario) -> str | None:
    hardware = scenario.hardware is not None
    if not hardware and (args.dry_run or args.step or args.reference or args.save_reference or args.record_camera):
        return (f"--dry-run, --step, --reference and --record-camera need a scene with a hardware: section "
                f"({scenario.source} is simulated)")
    if hardware and args.teleport:
        return "--teleport is simulation only (a real arm moves through free space)"
    if args.save_reference and not args.dry_run:
        return "--save-reference needs --dry-run (capture the empty bin without moving)"
    return None


def _hardware_stops(scenario) -> tuple:
    if scenario.hardware is None:
        return ()
    from picking.hardware.safety import OperatorAbort, OutsideWorkspace, SafetyStop
    from picking.hardware.session import StopSession

    return (SafetyStop, OperatorAbort, OutsideWorkspace, StopSession)


def _hardware_session(args, scenario, observer, out):
    """The real cell behind the environment's interface (picking.hardware.session)."""
    import dataclasses

    import numpy as np

    from picking.hardware.session import HardwareSession, StopSession
    from picking.hardware.station import make_hardware_station

    if args.reference:
        try:
            reference = np.load(args.reference, allow_pickle=False)  # never unpickle a user's file
        except (ValueError, OSError) as e:
            raise ValueError(f"--reference {args.reference}: not a heightmap .npy file ({e})") from None
        if reference.shape != (4, 60, 80):
            raise ValueError(f"{args.reference}: expected a (4, 60, 80) heightmap, got {reference.shape}")
    else:
        from picking.env import PickingEnv

        print("no --reference: the object mask compares against the simulated empty bin", file=out)
        reference = PickingEnv(dataclasses.replace(scenario, hardware=None)).reference

    def ask(question: str) -> bool:
        answer = input(f"{question} [y/N/q] ").strip().lower()
        if answer in ("q", "quit"):
            raise StopSession("the operator ended the session")
        return answer in ("y", "yes")

    station = make_hardware_station(scenario, record_camera=args.record_camera)
    session = HardwareSession(scenario, station, reference, dry_run=args.dry_run, ask=ask if args.step else None,
                              observer=observer, log=lambda text: print(text, file=out))
    if args.save_reference:
        np.save(args.save_reference, session.capture().heightmap)
        print(f"reference heightmap: {args.save_reference}", file=out)
    return session


def _summary(args, scenario, policy_name: str, session: _Session, env, overrides: dict, record,
             t_start: float) -> dict:
    objects, step_info = session.objects, session.step_info
    left = int(step_info.get("objects_left", objects))
    summary = {
        "scene": scenario.source, "seed": args.seed, "policy": policy_name, "objects": objects,
        "cleared": objects - left, "actions": int(step_info.get("actions", 0)),
        "grasps": int(step_info.get("grasps", 0)), "successful_grasps": int(step_info.get("successful_grasps", 0)),
        "shifts": int(step_info.get("shifts", 0)), "completed": bool(left == 0),
        "wall_s": round(time.perf_counter() - t_start, 2), "recording": str(record) if record else None,
        "ended": session.ended, "decisions": args.decisions, "policy_overrides": overrides,
        "actions_by_source": dict(sorted(env.tally.by_source.items())) if env.tally else {},
    }
    if session.stopped is not None:
        summary["stopped"] = f"{type(session.stopped).__name__}: {session.stopped}"
    if session.interrupted is not None:
        summary["interrupted"] = "SIGTERM" if isinstance(session.interrupted, _Terminated) else "SIGINT"
    return summary


def _outcome(action, info: dict) -> str:
    from picking.recording import describe_outcome

    return describe_outcome(action, info)
