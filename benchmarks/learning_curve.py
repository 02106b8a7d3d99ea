"""Learning curves from training runs' metrics.jsonl: grasp success (last 100 executed grasps; dashed,
those the learner chose; dotted, the learner's grasp choices with a rejected one as not held; each where
logged), the share of the learner's last 100 actions that validation
rejected (where logged), and clearance (last 20 episodes) against env steps. A run that learned from the
heuristic's demonstrations first (``demo_steps``, picking/demonstrations.py) is drawn after them: its
online steps start where the demonstrations' env steps end, and the demonstrations' span is shaded with
the heuristic's grasp success in them.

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

from picking.demonstrations import DATASET, played_steps
from picking.primitives import Primitive


def read(run: Path) -> list[dict]:
    rows = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        rows[row["env_step"]] = row  # a resumed run repeats steps after its checkpoint: keep the latest
    return [rows[k] for k in sorted(rows)]


def demonstrations(run: Path) -> tuple[int, float | None, int]:
    """(env steps, grasp success in % or None, pretraining updates) of the run's own demonstrations
    (RUN/demonstrations, collected by ``demo_steps``); (0, None, 0) for a run without them."""
    import numpy as np

    replay_path = run / DATASET / "replay.npz"
    steps = played_steps([replay_path])  # the same count as the run's summary
    if not steps:
        return 0, None, 0
    with np.load(replay_path) as replay:  # two arrays read, not the heightmaps
        grasps = replay["primitive"] == int(Primitive.GRASP)
        held = replay["reward"][grasps] > 0.5
    config = json.loads((run / "config.json").read_text()) if (run / "config.json").is_file() else {}
    return steps, (100.0 * float(held.mean()) if grasps.any() else None), int(config.get("pretrain_updates", 0))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", default="docs/learning_curve.png")
    args = p.parse_args()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    for run in args.runs:
        demo_steps, demo_grasps, pretrain = demonstrations(run)
        # Online rows only once an env step has been played (the line logged after pretraining has none).
        rows = [dict(r, env_step=r["env_step"] + demo_steps) for r in read(run) if r["episodes"] or r["env_step"]]
        steps = [r["env_step"] for r in rows]
        line, = axes[0].plot(steps, [r["grasp_success_100"] for r in rows], label=run.name)
        if demo_steps:
            for ax in axes:
                ax.axvspan(0, demo_steps, color=line.get_color(), alpha=0.08)
            if demo_grasps is not None:
                axes[0].hlines(demo_grasps, 0, demo_steps, color=line.get_color(), lw=1,
                               label=f"{run.name}, the heuristic's demonstrations")
            axes[2].text(demo_steps / 2, 4, f"{demo_steps:,} demonstration steps,\nthen {pretrain:,} updates offline",
                         ha="center", fontsize=7, color=line.get_color())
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
        ended = [(r["env_step"], r["clearance_20"]) for r in rows if r["episodes"]]  # none ended yet: no value
        if ended:
            axes[2].plot(*zip(*ended), color=line.get_color(), label=run.name)
    titles = ("grasp success, last 100 grasps (%)", "learner's actions rejected by validation, last 100 (%)",
              "clearance, last 20 episodes (%)")
    for ax, title in zip(axes, titles):
        ax.set_xlabel("env steps")
        ax.set_title(title, fontsize=10)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].text(0.01, 0.02, "training episodes: epsilon-greedy with the heuristic (each run's schedule: its config.json)",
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
