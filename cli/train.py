"""`picking-cli train`: train a policy; running the same command again resumes from the last checkpoint."""

from __future__ import annotations

import argparse
import json
import sys

from picking.policies.registry import ALGORITHMS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="train", help="training scene (default: train, 1-4 cubes and rods)")
    p.add_argument("--out", required=True, help="run folder, e.g. runs/hybrid (checkpoints, metrics, policy.pt)")
    p.add_argument("--steps", type=int, default=2000, help="total env steps (default: 2000)")
    p.add_argument("--workers", type=int, default=1,
                   help="env workers as Ray actors (default: 1; 0 runs one worker in-process without Ray)")
    p.add_argument("--ray-address", default=None, help="join this Ray cluster instead of starting a local Ray")
    p.add_argument("--algo", default="hybrid_sac", choices=tuple(ALGORITHMS),
                   help="; ".join(f"{a.name}: {a.doc}" for a in ALGORITHMS.values()))
    p.add_argument("--max-minutes", type=float, default=None,
                   help="wall-time budget of the whole run, resumes counted: past it, the workers finish their "
                        "episodes and training stops (default: none, --steps alone decides)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--updates-per-step", type=float, default=1.0, help="learner updates per env step (default: 1)")
    p.add_argument("--checkpoint-every", type=float, default=300.0, help="seconds between checkpoints (default: 300)")
    p.add_argument("--learner-threads", type=int, default=1,
                   help="torch threads of the learner (default: 1, it shares the machine with the env workers; "
                        "2 made an update 1.4x faster here while the one worker waits for the learner)")
    p.add_argument("--warmup", type=int, default=32, help="env steps before the first update (default: 32)")
    p.add_argument("--heuristic-random-yaw", type=float, default=0.3,
                   help="share of the heuristic's exploration grasps with a uniformly random yaw, 0-1 (default: 0.3; "
                        "0: always its principal-axis yaw)")
    p.add_argument("--store-rejected", action="store_true",
                   help="store actions that validation rejected as r = 0, s' = s transitions (the code before; "
                        "default: they are not stored)")
    p.add_argument("--no-heuristic-fallback", action="store_true",
                   help="step a learner action that validation rejects (the code before; default: the heuristic's "
                        "action runs instead, and the rejection still counts in policy_rejected_100)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary at the end")


def main(args: argparse.Namespace) -> int:
    import torch

    from picking.training import TrainConfig, Trainer

    if args.learner_threads < 1:
        raise SystemExit(f"--learner-threads must be >= 1, got {args.learner_threads}")
    if not 0.0 <= args.heuristic_random_yaw <= 1.0:
        raise SystemExit(f"--heuristic-random-yaw must lie in [0, 1], got {args.heuristic_random_yaw}")
    if args.max_minutes is not None and args.max_minutes <= 0:
        raise SystemExit(f"--max-minutes must be > 0, got {args.max_minutes}")
    torch.set_num_threads(args.learner_threads)
    config = TrainConfig(scene=args.scene, algo=args.algo, steps=args.steps, workers=args.workers,
                         updates_per_step=args.updates_per_step, warmup_steps=args.warmup,
                         checkpoint_every_s=args.checkpoint_every, seed=args.seed, ray_address=args.ray_address,
                         max_minutes=args.max_minutes, heuristic_random_yaw=args.heuristic_random_yaw,
                         store_rejected=args.store_rejected, heuristic_fallback=not args.no_heuristic_fallback)
    from picking.training import TrainingError

    try:
        trainer = Trainer(config, args.out, progress=not args.no_progress)
    except TrainingError as exc:
        print(f"picking-cli train: {exc}", file=sys.stderr)
        return 2
    if trainer.env_steps:
        print(f"resuming {args.out} at env step {trainer.env_steps} ({trainer.updates} updates)")
    summary = trainer.train()
    print(json.dumps(summary) if args.json else
          f"trained {summary['env_steps']} env steps, {summary['updates']} updates in {summary['wall_s']} s; "
          f"policy: {summary['policy']}")
    return 0
