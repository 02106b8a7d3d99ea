"""Learning curves from training runs' metrics.jsonl: grasp success (last 100 executed grasps; dashed,
those the learner chose; dotted, the learner's grasp choices with a rejected one as not held; each where
logged), the share of the learner's last 100 actions that validation
rejected (where logged), and clearance (last 20 episodes) against env steps.

    .venv/bin/python benchmarks/learning_curve.py runs/hybrid runs/berscheid --out docs/learning_curve.png
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def read(run: Path) -> list[dict]:
    rows = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        rows[row["env_step"]] = row  # a resumed run repeats steps after its checkpoint: keep the latest
    return [rows[k] for k in sorted(rows)]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", default="docs/learning_curve.png")
    args = p.parse_args()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    for run in args.runs:
        rows = read(run)
        steps = [r["env_step"] for r in rows]
        line, = axes[0].plot(steps, [r["grasp_success_100"] for r in rows], label=run.name)
        own = [(r["env_step"], r["policy_grasp_success_100"]) for r in rows
               if r.get("policy_grasp_success_100") is not None]  # absent in lines logged before it existed
        if own:
            axes[0].plot(*zip(*own), ls="--", color=line.get_color(), label=f"{run.name}, policy's own grasps")
        chosen = [(r["env_step"], r["policy_grasp_attempts_held_100"]) for r in rows
                  if r.get("policy_grasp_attempts_held_100") is not None]
        if chosen:
            axes[0].plot(*zip(*chosen), ls=":", color=line.get_color(),
                         label=f"{run.name}, policy's grasp choices (rejected = not held)")
        rejected = [(r["env_step"], r["policy_rejected_100"]) for r in rows if r.get("policy_rejected_100") is not None]
        if rejected:
            axes[1].plot(*zip(*rejected), color=line.get_color(), label=run.name)
        axes[2].plot(steps, [r["clearance_20"] for r in rows], color=line.get_color(), label=run.name)
    titles = ("grasp success, last 100 grasps (%)", "learner's actions rejected by validation, last 100 (%)",
              "clearance, last 20 episodes (%)")
    for ax, title in zip(axes, titles):
        ax.set_xlabel("env steps")
        ax.set_title(title, fontsize=10)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].text(0.01, 0.02, "training episodes: epsilon-greedy with the heuristic (0.9 -> 0.2 over 2000 steps)",
                 transform=axes[0].transAxes, fontsize=7)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, out)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
