"""The README's front table from the committed cells of Tables I-II (``docs/results/tables/cells/``): per
setting, the shipped policy, its networks alone, the paper's row, the baseline and the heuristic, and who
chose the shipped policy's executed actions.

    python benchmarks/front_table.py [--cells docs/results/tables/cells]

Figures are clearance / completion / grasp success / action efficiency in %, grasp success with held /
attempted grasps beside it; a cell not run yet shows as "not run".
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.paper_tables import PAPER  # noqa: E402  (after the repo is on the path)

ROWS = (("randomized bin", "random-full"), ("close to the walls", "close_to_wall-full"),
        ("unseen objects, randomized", "random-U"), ("unseen objects, close to the walls", "close_to_wall-U"))
COLUMNS = (("shipped policy", "ours"), ("networks only", "ours_networks"), ("Berscheid et al. baseline", "berscheid"),
           ("scripted heuristic", "heuristic"))
SOURCES = (("the heuristic's handoffs", "heuristic"), ("heuristic poses", "heuristic_pose"),
           ("the critic's grid", "grid"), ("sampled parameters", "sampled"), ("the actor", "actor"))


# Where a cell has not been run with today's code yet, the earlier one stands in, marked.
EARLIER = {"berscheid": ("baseline_before_rules", "†"), "ours": ("ours_before_rerun", "")}


def figures(cell: dict | None, mark: str = "") -> str:
    if cell is None:
        return "not run yet"
    s = cell["summary"]
    return (f"{cell['clearance']:.1f} / {cell['completion']:.0f} / {cell['grasp_success']:.1f} "
            f"({s['successful_grasps']}/{s['grasps']}) / {cell['action_efficiency']:.1f}{mark}")


def shares(cell: dict | None) -> str:
    """Shares of the executed actions by source (executed denominators)."""
    if cell is None or "actions_by_source" not in cell["summary"]:
        return "not counted"
    by = cell["summary"]["actions_by_source"]
    executed = sum(c["executed"] for c in by.values())
    if not executed:
        return "none executed"
    return ", ".join(f"{100 * by.get(key, {}).get('executed', 0) / executed:.0f} %" for _, key in SOURCES) \
        + f" of {executed:,}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", default=str(REPO / "docs/results/tables/cells"))
    args = p.parse_args()
    cells = Path(args.cells)

    def load(name: str, folder: Path = cells) -> dict | None:
        path = folder / f"{name}.json"
        return json.loads(path.read_text()) if path.exists() else None

    def cell_or_earlier(name: str, slug: str) -> tuple[dict | None, str]:
        found = load(name)
        if found is None and slug in EARLIER:
            folder, mark = EARLIER[slug]
            return load(name, cells.parent / folder), mark
        return found, ""

    head = ["bin"] + [title for title, _ in COLUMNS[:2]] + ["the paper's"] + [title for title, _ in COLUMNS[2:]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    marks: set[str] = set()  # the marks of earlier cells standing in
    for title, cell in ROWS:
        setting, variant = cell.split("-")
        found = [cell_or_earlier(f"{cell}-{slug}", slug) for _, slug in COLUMNS]
        marks.update(mark for result, mark in found if result is not None and mark)
        row = [figures(*pair) for pair in found]
        paper = PAPER.get((setting, variant, "Ours"))
        row.insert(2, " / ".join(f"{v:g}" for v in paper) if paper else "")
        lines.append(f"| {title} | " + " | ".join(row) + " |")
    lines += ["", "Who chose the shipped policy's executed actions (" + ", ".join(t for t, _ in SOURCES) + "):", ""]
    lines += [f"- {title}: {shares(load(f'{cell}-ours'))}" for title, cell in ROWS]
    if "†" in marks:
        lines += ["", "† the baseline before its generic decision rules (docs/results/tables/baseline_before_rules/)."]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
