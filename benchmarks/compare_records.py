"""Whether two evaluations of the same seeds gave the same episodes: every record's outcome (objects,
cleared, actions, grasps, held, shifts, completion, why it ended, who chose its actions) compared seed by
seed; wall times are left out. Exit status 0 when all are the same, 1 otherwise.

    python benchmarks/compare_records.py before.json after.json [more_before.json more_after.json ...]

The behaviour check of a refactor (docs/results.md): ``picking-cli eval ... --json`` on the same seeds at
the commit before and after it, then this.
"""

from __future__ import annotations

import json
import sys

VARY = {"wall_s"}  # differs from run to run; everything else is the episode's outcome


def same_records(before: dict, after: dict) -> tuple[int, int, list[str]]:
    """(records that agree, records compared, one line per difference)."""
    a = {r["seed"]: r for r in before["records"]}
    b = {r["seed"]: r for r in after["records"]}
    seeds = sorted(set(a) & set(b))
    diffs = []
    for seed in seeds:
        keys = (set(a[seed]) | set(b[seed])) - VARY
        # actions_by_source is newer than some records: compared where both have it.
        if "actions_by_source" not in a[seed] or "actions_by_source" not in b[seed]:
            keys.discard("actions_by_source")
        changed = sorted(k for k in keys if a[seed].get(k) != b[seed].get(k))
        if changed:
            diffs.append(f"seed {seed}: " + ", ".join(f"{k} {a[seed].get(k)!r} -> {b[seed].get(k)!r}" for k in changed))
    return len(seeds) - len(diffs), len(seeds), diffs


def main(argv: list[str]) -> int:
    if len(argv) < 2 or len(argv) % 2:
        print(__doc__.strip().splitlines()[3].strip(), file=sys.stderr)
        return 2
    all_same = True
    for before_path, after_path in zip(argv[::2], argv[1::2]):
        with open(before_path) as f, open(after_path) as g:
            same, n, diffs = same_records(json.load(f), json.load(g))
        print(f"{after_path}: {same}/{n} records the same as {before_path}")
        for line in diffs:
            print("  " + line)
        all_same &= same == n and n > 0
    return 0 if all_same else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
