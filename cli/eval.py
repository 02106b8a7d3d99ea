"""`picking-cli eval`: evaluate a policy over seeded episodes with the paper's metrics.

Clearance, completion, grasp success and action efficiency (percent; see picking/evaluation.py for the
exact definitions). Episodes use seeds seed .. seed+N-1 and run in --workers spawn processes; the
numbers do not depend on the worker count.
"""

from __future__ import annotations

import argparse
import json
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", required=True,
                   help="policy file written by `picking-cli train`, or `heuristic` / `random`")
    p.add_argument("--scene", default="random", help="scene file or name in scenes/ (default: random)")
    p.add_argument("--episodes", type=int, default=10, help="number of episodes (default: 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default: 0)")
    p.add_argument("--grasp-only", action="store_true", help="the policy may only grasp (paper, Grasp Only)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default: 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--report", metavar="DIR", help="also write report.md and PNG plots into DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def main(args: argparse.Namespace) -> int:
    from picking.evaluation import evaluate, format_table, write_report

    if args.episodes < 1:
        print("picking-cli eval: --episodes must be at least 1", file=sys.stderr)
        return 2
    if args.workers < 1:
        print("picking-cli eval: --workers must be at least 1", file=sys.stderr)
        return 2
    try:
        result = evaluate(args.scene, args.policy, episodes=args.episodes, seed=args.seed,
                          grasp_only=args.grasp_only, workers=args.workers, progress=not args.no_progress)
    except (FileNotFoundError, ValueError) as e:
        print(f"picking-cli eval: {e}", file=sys.stderr)
        return 2
    if args.report:
        written = write_report(result, args.report)
        result["report"] = written
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result))
        if args.report:
            print(f"\nreport: {', '.join(result['report'])}")
    return 0
