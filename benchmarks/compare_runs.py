"""Two training runs side by side at the same env steps (their metrics.jsonl), for A/B runs of the learner.

For each env step in ``--every`` increments up to the shorter run: the learner's share of rejected actions,
its own executed grasps that held, its grasp choices that held (a rejected one held nothing; each over its
last 100), the training grasp success (heuristic included) and the clearance of the last 20 episodes, from
the first logged line at or past that step.

    python benchmarks/compare_runs.py runs/online-old runs/online-new --every 100
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from learning_curve import read

COLUMNS = ("policy_rejected_100", "policy_grasp_success_100", "policy_grasp_attempts_held_100", "grasp_success_100",
           "clearance_20", "updates", "wall_s")
SHOWN = {"policy_rejected_100": "rejected %", "policy_grasp_success_100": "own executed grasps held %",
         "policy_grasp_attempts_held_100": "own grasp choices held %", "updates": "updates"}


def at(rows: list[dict], step: int) -> dict | None:
    return next((r for r in rows if r["env_step"] >= step), None)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs=2, type=Path)
    p.add_argument("--every", type=int, default=100)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    rows = [read(run) for run in args.runs]
    last = min(r[-1]["env_step"] for r in rows)
    table = []
    for step in range(args.every, last + 1, args.every):
        line = {"env_step": step}
        for run, data in zip(args.runs, rows):
            row = at(data, step) or {}
            line[run.name] = {k: row.get(k) for k in COLUMNS}
        table.append(line)
    if args.json:
        print(json.dumps(table, indent=1))
        return 0
    fmt = lambda v: "-" if v is None else f"{v:.0f}"
    head = " | ".join(f"{run.name} {c}" for run in args.runs for c in SHOWN.values())
    print(f"| env step | {head} |")
    print("|---" * (1 + len(SHOWN) * len(args.runs)) + "|")
    for line in table:
        cells = " | ".join(fmt(line[run.name][k]) for run in args.runs for k in SHOWN)
        print(f"| {line['env_step']} | {cells} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
