"""The paper's Tables I and II (and their G / U ablations) for our policy and the baseline, side by side.

Runs ``picking.evaluation.evaluate`` for every (setting, variant, policy) cell with the same seeds and
writes ``DIR/cells/<cell>.json`` (one per cell, so an interrupted run keeps what it finished and a rerun
skips it) and ``DIR/tables.md`` with the paper's numbers beside ours. A cell is reused only while its
policy file is the one it was run with (SHA-256) and its episodes and seed are the ones asked for; a
retrained policy's cells run again, and with ``--no-run`` they are shown marked as from an earlier
policy file.

    .venv/bin/python benchmarks/paper_tables.py --episodes 100 --workers 2 --out runs/tables
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

from picking import atomic
from picking.evaluation import METRICS, evaluate, policy_digest

SETTINGS = {"random": ("random", "unseen"), "close_to_wall": ("close_to_wall", "unseen_close_to_wall")}
VARIANTS = ("full", "G", "U")  # full policy, grasp only, unseen objects
TITLES = {"random": "Table I: randomized bin", "close_to_wall": "Table II: close-to-wall bin"}
POLICIES = {"Ours": "models/policies/default.pt", "Berscheid et al.": "models/policies/berscheid.pt",
            "Heuristic": "heuristic"}
# Paper, Tables I-II and appendix (clearance, completion, grasp success, action efficiency).
PAPER = {
    ("random", "full", "Berscheid et al."): (72, 32, 30, 70), ("random", "full", "Ours"): (96, 85, 80, 76),
    ("random", "G", "Berscheid et al."): (68.3, 21.7, 27.4, 64.5), ("random", "G", "Ours"): (85, 51, 55, 85),
    ("random", "U", "Berscheid et al."): (31.9, 1.5, 43.5, 41.9), ("random", "U", "Ours"): (82.4, 53, 46, 73),
    ("close_to_wall", "full", "Berscheid et al."): (48, 1, 15, 66),
    ("close_to_wall", "full", "Ours"): (88, 66, 40, 34),
    ("close_to_wall", "G", "Berscheid et al."): (23.8, 1.6, 7.7, 62.3),
    ("close_to_wall", "G", "Ours"): (72, 30, 33, 72),
    ("close_to_wall", "U", "Berscheid et al."): (33.7, 0.9, 11.6, 80),
    ("close_to_wall", "U", "Ours"): (77, 49, 39, 62),
}


def code_version() -> str | None:
    """The commit the cells run with (``+dirty`` when the work tree differs), None outside a git checkout:
    a cell's JSON names the code as well as the policy file."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent).stdout.strip()

    try:
        # the policy files are named by their own SHA-256; a freshly copied one does not make the code dirty
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ":/", ":(exclude,top)models/policies")
        return git("rev-parse", "--short", "HEAD") + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return None


def cells(policies: list[str], variants: tuple[str, ...] = VARIANTS):
    for setting, (scene, unseen) in SETTINGS.items():
        for variant in variants:
            for name in policies:
                yield setting, variant, name, (unseen if variant == "U" else scene), variant == "G"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=1000, help="first episode seed (training used other seeds)")
    p.add_argument("--out", default="runs/tables")
    p.add_argument("--policies", default="Ours,Berscheid et al.", help="comma-separated names from POLICIES")
    p.add_argument("--variants", default="full,G,U", help="comma-separated: full, G (grasp only), U (unseen)")
    p.add_argument("--settings", default="random,close_to_wall",
                   help="comma-separated settings to run; tables.md shows the finished cells of all")
    p.add_argument("--no-run", action="store_true", help="only assemble tables.md from the finished cells")
    args = p.parse_args()
    out = Path(args.out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    names = [n.strip() for n in args.policies.split(",")]
    variants = tuple(v.strip() for v in args.variants.split(","))
    settings = tuple(v.strip() for v in args.settings.split(","))
    unknown = [v for v in variants if v not in VARIANTS] + [v for v in settings if v not in SETTINGS]
    unknown += [n for n in names if n not in POLICIES]
    if unknown:
        p.error(f"unknown {', '.join(map(repr, unknown))}; variants: {', '.join(VARIANTS)}; settings: "
                f"{', '.join(SETTINGS)}; policies: {', '.join(POLICIES)}")
    digests = {name: policy_digest(POLICIES[name]) for name in names}
    results, stale = {}, set()
    for setting, variant, name, scene, grasp_only in cells(names, variants):
        key = f"{setting}-{variant}-{name.split()[0].lower()}"
        path = out / "cells" / f"{key}.json"
        run_here = not args.no_run and setting in settings
        if path.exists():
            result = json.loads(path.read_text())
            current = result.get("policy_sha256") == digests[name]
            same_run = (result["episodes"], result["seed"]) == (args.episodes, args.seed)
            if (current and same_run) or not run_here:
                results[(setting, variant, name)] = result
                if not current:
                    stale.add((setting, variant, name))
                continue
        if not run_here:
            continue
        print(f"== {key}: {POLICIES[name]} on {scene}{' (grasp only)' if grasp_only else ''}", flush=True)
        code = code_version()  # before the run: its workers import the code as it is now
        result = evaluate(scene, POLICIES[name], episodes=args.episodes, seed=args.seed, grasp_only=grasp_only,
                          workers=args.workers)
        result["code"] = code
        atomic.write_text(path, json.dumps(result, indent=1))
        results[(setting, variant, name)] = result
    lines = [f"Seeds from {args.seed}, episodes per cell in the last column; "
             "paper's numbers (100 episodes, MuJoCo) in parentheses.", ""]
    for setting in SETTINGS:
        lines += [f"**{TITLES[setting]}**", "",
                  "| method | clearance | completion | grasp success | action efficiency | episodes |",
                  "|---|---|---|---|---|---|"]
        for variant in VARIANTS:
            for name in names:
                r = results.get((setting, variant, name))
                if r is None:
                    continue
                paper = PAPER.get((setting, variant, name))
                cols = [f"{r[m]:.0f}" + (f" ({paper[i]:g})" if paper else "") for i, m in enumerate(METRICS)]
                label = name + ("" if variant == "full" else f" ({variant})")
                label += " †" if (setting, variant, name) in stale else ""
                lines.append(f"| {label} | " + " | ".join(cols) + f" | {r['episodes']} |")
        lines.append("")
    lines.append("G = grasp only (the last step network, paper appendix), U = unseen objects (cans, elongated "
                 "boxes, balls, tubes). Heuristic = the change-detection exploration policy (`--policy "
                 f"heuristic`). Per-cell JSON with every episode: `{out}/cells/`.")
    if stale:
        lines += ["", "† run with an earlier version of the policy file, not yet rerun with the current one."]
    atomic.write_text(out / "tables.md", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
