"""`picking-cli eval`: evaluate a policy over seeded episodes with the paper's metrics.

Clearance, completion, grasp success and action efficiency (percent; see picking/evaluation.py for the
exact definitions). Episodes use seeds seed .. seed+N-1 and run in --workers spawn processes; the
numbers do not depend on the worker count.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .arguments import add_decision_arguments, decision_overrides, non_negative_int, positive_int


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", required=True,
                   help="policy file written by `picking-cli train`, a shipped policy by name (`default`, "
                        "`berscheid`), or `heuristic` / `random`")
    p.add_argument("--scene", default="random", help="scene file or name in scenes/ (default: random)")
    p.add_argument("--episodes", type=positive_int, default=10, help="number of episodes (default: 10)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the first episode (default: 0)")
    add_decision_arguments(p)
    p.add_argument("--grasp-only", action="store_true", help="the policy may only grasp (paper, Grasp Only)")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="worker processes, or with --ray-address actors on the cluster (default: 1)")
    p.add_argument("--ray-address", metavar="ADDR", default=None,
                   help="run the episodes on this Ray cluster (host:port of its head, or auto); the code, the "
                        "scene and the policy file travel with them")
    p.add_argument("--resume", metavar="FILE", default=None,
                   help="keep every finished episode in FILE; the same command with the same FILE goes on where "
                        "a stopped evaluation ended (same scene, policy file, decisions and code)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--report", metavar="DIR", help="also write report.md and PNG plots into DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def main(args: argparse.Namespace) -> int:
    from picking.evaluation import EvaluationError, evaluate
    from picking.interrupts import Terminated
    from picking.reports import check_output_dir, format_table, report_paths, write_report

    if args.episodes < 1:
        print("picking-cli eval: --episodes must be at least 1", file=sys.stderr)
        return 2
    if args.workers < 1:
        print("picking-cli eval: --workers must be at least 1", file=sys.stderr)
        return 2
    try:
        if args.report:
            check_output_dir(args.report)  # before the episodes, not after them
        if args.resume and not Path(args.resume).resolve().parent.is_dir():
            raise ValueError(f"--resume {args.resume}: folder {Path(args.resume).resolve().parent} does not exist")
        overrides = decision_overrides(args.policy_set)
        result = evaluate(args.scene, args.policy, episodes=args.episodes, seed=args.seed,
                          grasp_only=args.grasp_only, workers=args.workers, progress=not args.no_progress,
                          decisions=args.decisions, overrides=overrides, ray_address=args.ray_address,
                          resume=args.resume)
    except (FileNotFoundError, ValueError, EvaluationError) as e:
        print(f"picking-cli eval: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: the workers have stopped
        kept = (f"; {args.resume} keeps the finished episodes and the same command goes on after them"
                if args.resume else "")
        print(f"picking-cli eval: interrupted{kept}", file=sys.stderr)
        return 143 if isinstance(e, Terminated) else 130
    # The results first: a report that cannot be written must not lose them.
    shown = {**result, "report": report_paths(args.report)} if args.report else result
    if args.json:
        print(json.dumps(shown, indent=2), flush=True)
    else:
        print(format_table(result), flush=True)
    if args.report:
        try:
            written = write_report(result, args.report)
        except OSError as e:
            print(f"picking-cli eval: could not write the report into {args.report}: "
                  f"{e.strerror or e}{f' ({e.filename})' if e.filename else ''}", file=sys.stderr)
            return 1
        if not args.json:
            print(f"\nreport: {', '.join(written)}")
    return 0
