"""`picking-cli collect`: a fixed dataset of heuristic transitions for offline benchmarks (critic_fit.py)."""

from __future__ import annotations

import argparse
import json

from .arguments import positive_int, share


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="dataset folder (replay.npz, collect.json), e.g. runs/dataset")
    p.add_argument("--scene", default="train", help="scene file or name (default: train)")
    p.add_argument("--steps", type=positive_int, default=2000, help="env steps in all (default: 2000)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes, one env each (default: 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", type=share, default=0.3, help="heuristic exploration noise, 0-1 (default: 0.3)")
    p.add_argument("--random-yaw-share", type=share, default=0.5,
                   help="share of grasps with a uniformly random yaw, 0-1 (default: 0.5)")
    p.add_argument("--json", action="store_true", help="print the JSON summary")


def main(args: argparse.Namespace) -> int:
    import sys

    from picking.collect import CollectConfig, collect
    from picking.interrupts import Terminated
    from picking.scenario import load_scenario

    load_scenario(args.scene)  # a bad scene fails here, in one line, before any worker starts
    config = CollectConfig(scene=args.scene, steps=args.steps, workers=args.workers, seed=args.seed,
                           noise=args.noise, random_yaw_share=args.random_yaw_share)
    try:
        summary = collect(config, args.out, show_progress=not args.json)
    except ValueError as e:
        print(f"picking-cli collect: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        print(f"picking-cli collect: interrupted; the workers stopped, {args.out} keeps the chunks they finished "
              "and the same command goes on after them", file=sys.stderr)
        return 143 if isinstance(e, Terminated) else 130
    print(json.dumps(summary) if args.json else
          f"collected {summary['steps']} env steps ({summary['stored']} stored, {summary['rejected']} rejected) "
          f"in {summary['wall_s']} s: {summary['replay']}")
    return 0
