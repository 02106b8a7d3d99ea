"""Two evaluation results on the same seeds, side by side: the four metrics of each and paired bootstrap
95 % intervals of their differences (B - A, resampling seeds; each metric recomputed over the resampled
episodes, so pooled ones such as grasp success weigh episodes by their grasps, as the metric does).

    .venv/bin/python benchmarks/compare_cells.py OLD.json NEW.json   # cells of paper_tables or eval --json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from picking.evaluation import METRICS, EpisodeRecord, metrics


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("--resamples", type=int, default=5000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    a, b = (json.loads(path.read_text()) for path in (args.a, args.b))
    ra = {r["seed"]: r for r in a["records"]}
    rb = {r["seed"]: r for r in b["records"]}
    seeds = sorted(ra.keys() & rb.keys())
    if not seeds:
        raise SystemExit(f"{args.a} and {args.b} share no episode seeds")
    pairs = [(EpisodeRecord.from_dict(ra[s]), EpisodeRecord.from_dict(rb[s])) for s in seeds]

    def diff(idx) -> dict[str, float]:
        before, after = metrics([pairs[i][0] for i in idx]), metrics([pairs[i][1] for i in idx])
        return {m: after[m] - before[m] for m in METRICS}

    rng = np.random.default_rng(args.seed)
    draws = [diff(rng.integers(0, len(seeds), len(seeds))) for _ in range(args.resamples)]
    full = diff(range(len(seeds)))
    report = {
        "seeds": len(seeds),
        "a": {m: round(a[m], 1) for m in METRICS} if len(seeds) == len(ra) else "metrics over other seeds too",
        "b": {m: round(b[m], 1) for m in METRICS} if len(seeds) == len(rb) else "metrics over other seeds too",
    }
    for m in METRICS:
        report[f"{m}_diff"] = round(full[m], 2)
        report[f"{m}_diff_95"] = [round(float(v), 2) for v in np.percentile([d[m] for d in draws], [2.5, 97.5])]
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
