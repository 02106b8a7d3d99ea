"""`picking-cli reachability`: builds the map of where the arm reaches in a scene's cell
(:mod:`picking.reachability`) into models/reachability/, the shipped copy that fresh checkouts use.
A cell without a shipped or cached map builds its own on first use, on one core."""

from __future__ import annotations

import argparse

from .arguments import positive_int


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="random", help="scene file or name in scenes/ (default: random)")
    p.add_argument("--processes", type=positive_int, default=None, help="worker processes (default: every core)")


def main(args: argparse.Namespace) -> int:
    from picking import reachability
    from picking.action_space import Primitive
    from picking.scenario import load_scenario
    from picking.validation import Validator

    m = reachability.build(Validator(load_scenario(args.scene)), processes=args.processes)
    reachability.SHIPPED_DIR.mkdir(parents=True, exist_ok=True)
    path = reachability.SHIPPED_DIR / f"{m.key}.npz"
    reachability.save(m, path)
    share = {p.name.lower(): (round(float(m.path[p].mean()), 3), round(float((m.path[p] & m.clear[p]).mean()), 3))
             for p in Primitive}
    print(f"{path}: share of cells with a joint path, and with it clear: {share}")
    return 0
