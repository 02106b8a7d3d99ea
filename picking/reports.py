"""Evaluation output: the terminal table, and the report folder (report.md, plots, result.json) of
``picking-cli eval --report DIR``, checked before any episode runs and written atomically."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from picking import atomic
from picking.evaluation import METRIC_LABELS, METRICS


def format_table(result: dict[str, Any]) -> str:
    """A plain-text table of the metrics and the episodes."""
    lines = [f"policy {result['policy']}  scene {result['scene']}  episodes {result['episodes']}  "
             f"seed {result['seed']}{'  grasp-only' if result.get('grasp_only') else ''}", ""]
    width = max(len(v) for v in METRIC_LABELS.values())
    for key in METRICS:
        lines.append(f"  {METRIC_LABELS[key]:<{width}}  {result[key]:6.1f} %")
    lines.append("")
    header = f"  {'seed':>6} {'objects':>7} {'cleared':>7} {'actions':>7} {'grasps':>6} {'success':>7} " \
             f"{'shifts':>6} {'done':>5} {'wall_s':>7}  end"
    lines.append(header)
    for r in result["records"]:
        end = r["truncated_reason"] or "bin empty"
        lines.append(f"  {r['seed']:>6} {r['objects']:>7} {r['cleared']:>7} {r['actions']:>7} {r['grasps']:>6} "
                     f"{r['successful_grasps']:>7} {r['shifts']:>6} {'yes' if r['completed'] else 'no':>5} "
                     f"{r['wall_s']:>7.1f}  {end}")
    lines.append("")
    lines.append(f"  wall {result['wall_s']:.1f} s with {result['workers']} worker(s), "
                 f"{result['summary']['mean_wall_s']:.1f} s per episode")
    return "\n".join(lines)


def _markdown(result: dict[str, Any]) -> str:
    s = result["summary"]
    lines = [
        f"# Evaluation: {result['policy']} on {result['scene']}",
        "",
        f"{result['episodes']} episodes, seeds {result['seed']}..{result['seed'] + result['episodes'] - 1}"
        f"{', grasp only' if result.get('grasp_only') else ''}; {s['completed_episodes']} completed, "
        f"{s['cleared']}/{s['objects']} objects cleared, {s['actions']} actions "
        f"({s['grasps']} grasps, {s['successful_grasps']} successful, {s['shifts']} shifts).",
        "",
        "| Method | Clearance | Completion | Grasp Succ. | Action Eff. |",
        "|---|---|---|---|---|",
        f"| {result['policy']} | {result['clearance']:.1f} | {result['completion']:.1f} | "
        f"{result['grasp_success']:.1f} | {result['action_efficiency']:.1f} |",
        "",
        "Metrics in %. Grasp success counts an episode without a grasp attempt as 0 %; action efficiency "
        "averages objects/actions over completed episodes only (0 when none completed).",
        "",
        "![metrics](metrics.png)",
        "",
        "![episodes](episodes.png)",
        "",
        "| seed | objects | cleared | actions | grasps | successful | shifts | completed | end | wall s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["records"]:
        lines.append(f"| {r['seed']} | {r['objects']} | {r['cleared']} | {r['actions']} | {r['grasps']} | "
                     f"{r['successful_grasps']} | {r['shifts']} | {'yes' if r['completed'] else 'no'} | "
                     f"{r['truncated_reason'] or 'bin empty'} | {r['wall_s']:.1f} |")
    return "\n".join(lines) + "\n"


def _png(fig) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


REPORT_FILES = ("metrics.png", "episodes.png", "report.md", "result.json")


def report_paths(directory: str | os.PathLike) -> list[str]:
    """The files :func:`write_report` writes into ``directory``, in its order."""
    return [os.path.join(os.fspath(directory), name) for name in REPORT_FILES]


def check_output_dir(directory: str | os.PathLike) -> None:
    """Makes ``directory`` (with its parents) and checks a file can be written there, so that a run
    fails before its episodes rather than after them. Raises ValueError naming the directory."""
    import tempfile

    out = os.fspath(directory)
    try:
        os.makedirs(out, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-check-"):
            pass
    except OSError as e:
        raise ValueError(f"{out}: cannot write there: {e.strerror or e}") from None


def write_report(result: dict[str, Any], directory: str | os.PathLike) -> list[str]:
    """Writes report.md, metrics.png (bar chart of the four metrics), episodes.png (actions and cleared
    objects per episode) and result.json into ``directory``; returns the paths written."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = os.fspath(directory)
    os.makedirs(out, exist_ok=True)
    written = []

    fig, ax = plt.subplots(figsize=(6, 3.5))
    values = [result[k] for k in METRICS]
    bars = ax.bar([METRIC_LABELS[k] for k in METRICS], values, color=["#4c72b0", "#55a868", "#c44e52", "#8172b2"])
    for b, v in zip(bars, values):
        ax.text(b.get_x() + b.get_width() / 2, v + 1, f"{v:.1f}", ha="center", va="bottom", fontsize=9)
    ax.set_ylim(0, 110)
    ax.set_ylabel("%")
    ax.set_title(f"{result['policy']} on {result['scene_name']} ({result['episodes']} episodes)")
    atomic.write_bytes(os.path.join(out, "metrics.png"), _png(fig))
    plt.close(fig)
    written.append(os.path.join(out, "metrics.png"))

    recs = result["records"]
    seeds = [r["seed"] for r in recs]
    x = np.arange(len(recs))
    fig, ax = plt.subplots(figsize=(max(6, 0.35 * len(recs) + 2), 3.5))
    ax.bar(x - 0.2, [r["actions"] for r in recs], 0.4, label="actions")
    ax.bar(x + 0.2, [r["cleared"] for r in recs], 0.4, label="cleared")
    ax.plot(x, [r["objects"] for r in recs], "k_", markersize=12, label="objects")
    ax.set_xticks(x, [str(s) for s in seeds], rotation=90 if len(recs) > 20 else 0, fontsize=8)
    ax.set_xlabel("episode seed")
    ax.legend(fontsize=8)
    ax.set_title("per episode")
    atomic.write_bytes(os.path.join(out, "episodes.png"), _png(fig))
    plt.close(fig)
    written.append(os.path.join(out, "episodes.png"))

    atomic.write_bytes(os.path.join(out, "report.md"), _markdown(result).encode())
    written.append(os.path.join(out, "report.md"))
    atomic.write_bytes(os.path.join(out, "result.json"), (json.dumps(result, indent=2) + "\n").encode())
    written.append(os.path.join(out, "result.json"))
    return written
