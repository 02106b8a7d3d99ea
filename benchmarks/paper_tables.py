"""The paper's Tables I and II (and their G / U ablations) for our policy and the baseline, side by side.

Runs ``picking.evaluation.evaluate`` for every (setting, variant, policy) cell with the same seeds and
writes ``DIR/cells/<cell>.json`` (one per cell, so an interrupted run keeps what it finished and a rerun
skips it; a cell's finished episodes wait in ``DIR/partial/`` and a stopped cell resumes from them) and
``DIR/tables.md`` with the paper's numbers beside ours. A cell is reused only while its
policy file is the one it was run with (SHA-256) and its episodes and seed are the ones asked for; a
retrained policy's cells run again, and with ``--no-run`` they are shown marked as from an earlier
policy file. A policy is a file and how it decides (``--decisions``): "Ours, networks only" is the shipped
file taking nothing from the heuristic. A cell whose policy file matches no file committed under
``models/policies/`` (by SHA-256) is refused: every number names weights a reader can load.

    .venv/bin/python benchmarks/paper_tables.py --episodes 100 --workers 2 --out runs/tables
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path

from picking import atomic
from picking.evaluation import METRICS, evaluate, policy_digest

SETTINGS = {"random": ("random", "unseen"), "close_to_wall": ("close_to_wall", "unseen_close_to_wall")}
VARIANTS = ("full", "G", "U")  # full policy, grasp only, unseen objects
TITLES = {"random": "Table I: randomized bin", "close_to_wall": "Table II: close-to-wall bin"}
# name -> (policy, --decisions); the cell files are named by SLUGS
POLICIES = {"Ours": ("models/policies/default.pt", "shipped"),
            "Ours, networks only": ("models/policies/default.pt", "networks"),
            "Berscheid et al.": ("models/policies/berscheid.pt", "shipped"),
            "Heuristic": ("heuristic", "shipped")}
SLUGS = {"Ours": "ours", "Ours, networks only": "ours_networks", "Berscheid et al.": "berscheid",
         "Heuristic": "heuristic"}
REPO = Path(__file__).resolve().parents[1]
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


def committed_policy_digests() -> dict[str, str]:
    """{SHA-256: path} of every policy file committed under models/policies/ at HEAD."""
    def git(*args: str) -> bytes:
        return subprocess.run(["git", *args], capture_output=True, check=True, cwd=REPO).stdout

    paths = git("ls-tree", "-r", "--name-only", "HEAD", "--", "models/policies").decode().split()
    return {hashlib.sha256(git("show", f"HEAD:{path}")).hexdigest(): path for path in paths if path.endswith(".pt")}


def refusal(key: str, result: dict, committed: dict[str, str]) -> str | None:
    """Why a cell cannot be shown (its policy file is not a committed one), None when it can."""
    digest = result.get("policy_sha256")
    if digest is None or digest in committed:
        return None
    return (f"cell {key}: policy {result.get('policy')} has SHA-256 {digest[:12]}..., which matches no policy "
            f"file committed under models/policies/; rerun the cell with a committed file")


def cells(policies: list[str], variants: tuple[str, ...] = VARIANTS):
    for setting, (scene, unseen) in SETTINGS.items():
        for variant in variants:
            for name in policies:
                yield setting, variant, name, (unseen if variant == "U" else scene), variant == "G"


def _policy_names(text: str) -> list[str]:
    """Names from POLICIES in ``text``, longest first so that "Ours, networks only" is one name."""
    names, rest = [], text
    while rest.strip(" ,;"):
        rest = rest.strip(" ,;")
        match = next((n for n in sorted(POLICIES, key=len, reverse=True) if rest.startswith(n)), None)
        if match is None:
            return names + [rest]  # unknown: reported by the caller
        names.append(match)
        rest = rest[len(match):]
    return names


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=1000, help="first episode seed (training used other seeds)")
    p.add_argument("--out", default="runs/tables")
    p.add_argument("--policies", default="Ours,Ours, networks only,Berscheid et al.",
                   help="names from POLICIES separated by ';' or ','")
    p.add_argument("--variants", default="full,G,U", help="comma-separated: full, G (grasp only), U (unseen)")
    p.add_argument("--settings", default="random,close_to_wall",
                   help="comma-separated settings to run; tables.md shows the finished cells of all")
    p.add_argument("--no-run", action="store_true", help="only assemble tables.md from the finished cells")
    p.add_argument("--rerun", action="store_true", help="run the cells asked for even where a matching one exists")
    args = p.parse_args()
    out = Path(args.out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    names = _policy_names(args.policies)
    variants = tuple(v.strip() for v in args.variants.split(","))
    settings = tuple(v.strip() for v in args.settings.split(","))
    unknown = [v for v in variants if v not in VARIANTS] + [v for v in settings if v not in SETTINGS]
    unknown += [n for n in names if n not in POLICIES]
    if unknown:
        p.error(f"unknown {', '.join(map(repr, unknown))}; variants: {', '.join(VARIANTS)}; settings: "
                f"{', '.join(SETTINGS)}; policies: {', '.join(POLICIES)}")
    digests = {name: policy_digest(POLICIES[name][0]) for name in names}
    committed = committed_policy_digests()
    results, stale = {}, set()
    for setting, variant, name, scene, grasp_only in cells(names, variants):
        key = f"{setting}-{variant}-{SLUGS[name]}"
        path = out / "cells" / f"{key}.json"
        run_here = not args.no_run and setting in settings
        policy, decisions = POLICIES[name]
        if path.exists():
            result = json.loads(path.read_text())
            why = refusal(key, result, committed)
            if why:
                print(f"paper_tables: {why}", file=sys.stderr)
                return 2
            current = result.get("policy_sha256") == digests[name]
            same_run = ((result["episodes"], result["seed"], result.get("decisions", "shipped"))
                        == (args.episodes, args.seed, decisions))
            if (current and same_run and not args.rerun) or not run_here:
                results[(setting, variant, name)] = result
                if not current:
                    stale.add((setting, variant, name))
                continue
        if not run_here:
            continue
        if digests[name] is not None and digests[name] not in committed:
            print(f"paper_tables: {policy} is not a committed policy file (SHA-256 {digests[name][:12]}...); "
                  "commit it first", file=sys.stderr)
            return 2
        print(f"== {key}: {policy} ({decisions}) on {scene}{' (grasp only)' if grasp_only else ''}", flush=True)
        partial = out / "partial" / f"{key}.json"  # finished episodes, so a stopped cell goes on where it was
        partial.parent.mkdir(exist_ok=True)
        result = evaluate(scene, policy, episodes=args.episodes, seed=args.seed, grasp_only=grasp_only,
                          workers=args.workers, decisions=decisions, resume=partial)
        atomic.write_text(path, json.dumps(result, indent=1))
        partial.unlink()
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
