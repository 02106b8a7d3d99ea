"""`picking-cli train`: train a policy; running the same command again resumes from the last checkpoint.

One configuration path: ``TrainConfig``'s defaults, then a YAML file (``--config``, its top-level keys are
``TrainConfig`` fields, ``policy:`` holds fields of the algorithm's config), then the flags given on the
command line, then ``--set key=value`` overrides (``steps=500``, ``policy.alpha_lr=1e-3``). Everything is
checked strictly (``picking/typed_yaml.py``); ``--print-config`` shows the result, and the run folder keeps
it in ``config.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from picking.policies.registry import ALGORITHMS

# Command-line flags and the TrainConfig field each sets.
FLAGS = {
    "scene": "scene", "steps": "steps", "workers": "workers", "ray_address": "ray_address", "algo": "algo",
    "max_minutes": "max_minutes", "seed": "seed", "updates_per_step": "updates_per_step",
    "checkpoint_every": "checkpoint_every_s", "learner_threads": "learner_threads", "warmup": "warmup_steps",
    "heuristic_random_yaw": "heuristic_random_yaw", "store_rejected": "store_rejected",
    "no_heuristic_fallback": "heuristic_fallback",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from picking.training import TrainConfig

    d = TrainConfig()
    S = argparse.SUPPRESS  # only flags given on the command line override the file and the defaults
    p.add_argument("--out", required=True, help="run folder, e.g. runs/hybrid (checkpoints, metrics, policy.pt)")
    p.add_argument("--config", default=None, help="YAML file of TrainConfig fields and a policy: section (configs/)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one field after the file and the flags, e.g. steps=500 or policy.alpha_lr=1e-3 "
                        "(repeatable; the value is read as YAML)")
    p.add_argument("--print-config", action="store_true", help="print the resolved configuration and exit")
    p.add_argument("--scene", default=S, help=f"training scene (default: {d.scene}, 1-4 cubes and rods)")
    p.add_argument("--steps", type=int, default=S, help=f"total env steps (default: {d.steps})")
    p.add_argument("--workers", type=int, default=S,
                   help=f"env workers as Ray actors (default: {d.workers}; 0 runs one worker in-process without Ray)")
    p.add_argument("--ray-address", default=S, help="join this Ray cluster instead of starting a local Ray")
    p.add_argument("--algo", default=S, choices=tuple(ALGORITHMS),
                   help="; ".join(f"{a.name}: {a.doc}" for a in ALGORITHMS.values()) + f" (default: {d.algo})")
    p.add_argument("--max-minutes", type=float, default=S,
                   help="wall-time budget of the whole run, resumes counted: past it, the workers finish their "
                        "episodes and training stops (default: none, --steps alone decides)")
    p.add_argument("--seed", type=int, default=S, help=f"(default: {d.seed})")
    p.add_argument("--updates-per-step", type=float, default=S,
                   help=f"learner updates per env step (default: {d.updates_per_step:g})")
    p.add_argument("--checkpoint-every", type=float, default=S,
                   help=f"seconds between checkpoints (default: {d.checkpoint_every_s:g})")
    p.add_argument("--learner-threads", type=int, default=S,
                   help=f"torch threads of the learner (default: {d.learner_threads}, it shares the machine with the "
                        "env workers; 2 made an update 1.4x faster here while the one worker waits for the learner)")
    p.add_argument("--warmup", type=int, default=S, help=f"env steps before the first update (default: {d.warmup_steps})")
    p.add_argument("--heuristic-random-yaw", type=float, default=S,
                   help="share of the heuristic's exploration grasps with a uniformly random yaw, 0-1 "
                        f"(default: {d.heuristic_random_yaw:g}; 0: always its principal-axis yaw)")
    p.add_argument("--store-rejected", action="store_true", default=S,
                   help="store actions that validation rejected as r = 0, s' = s transitions (an older choice; "
                        "default: they are not stored)")
    p.add_argument("--no-heuristic-fallback", action="store_false", default=S,
                   help="step a learner action that validation rejects (an older choice; default: the heuristic's "
                        "action runs instead, and the rejection still counts in policy_rejected_100)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary at the end")


def resolve(args: argparse.Namespace):
    """The TrainConfig of this command line (defaults < --config < flags < --set); ConfigError when wrong."""
    from picking import typed_yaml
    from picking.training import TrainConfig

    values: dict = {}
    source = "the command line"
    if args.config:
        from pathlib import Path

        path = Path(args.config)
        if not path.is_file():
            raise typed_yaml.ConfigError(f"--config {path}: no such file")
        data = typed_yaml.parse_yaml(path.read_text(encoding="utf-8", errors="strict"), str(path))
        if not isinstance(data, dict):
            raise typed_yaml.ConfigError(f"{path}: expected a mapping of TrainConfig fields")
        values.update(data)
        source = f"{path} and the command line"
    for flag, field in FLAGS.items():
        if hasattr(args, flag):
            values[field] = getattr(args, flag)
    for item in args.set:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise typed_yaml.ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. steps=500 or policy.alpha_lr=1e-3")
        value = typed_yaml.parse_yaml(text, f"--set {key}")
        if key.startswith("policy."):
            values.setdefault("policy", {})
            values["policy"] = {**values["policy"], key.removeprefix("policy."): value}
        else:
            values[key] = value
    if not isinstance(values.get("policy", {}), dict):
        raise typed_yaml.ConfigError(f"{source}: field 'policy': expected a mapping of the algorithm's config fields")
    config = typed_yaml.build(TrainConfig, values, source)
    # The algorithm's own config, built now so a wrong policy field fails before anything starts.
    algorithm = ALGORITHMS.get(config.algo)
    if algorithm is None:
        raise typed_yaml.ConfigError(f"{source}: field 'algo': {config.algo!r}; choose one of {', '.join(ALGORITHMS)}")
    policy = algorithm.config(config.seed, config.batch_size, config.policy, source)
    return config, policy


def main(args: argparse.Namespace) -> int:
    import torch

    from picking.training import Trainer, TrainingError
    from picking.typed_yaml import ConfigError

    try:
        config, policy = resolve(args)
    except ConfigError as exc:
        print(f"picking-cli train: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(json.dumps({"train": dataclasses.asdict(config), "policy": dataclasses.asdict(policy)}, indent=2))
        return 0
    torch.set_num_threads(config.learner_threads)
    try:
        trainer = Trainer(config, args.out, progress=not args.no_progress)
    except (TrainingError, ConfigError) as exc:
        print(f"picking-cli train: {exc}", file=sys.stderr)
        return 2
    if trainer.env_steps:
        print(f"resuming {args.out} at env step {trainer.env_steps} ({trainer.updates} updates)")
    summary = trainer.train()
    print(json.dumps(summary) if args.json else
          f"trained {summary['env_steps']} env steps, {summary['updates']} updates in {summary['wall_s']} s; "
          f"policy: {summary['policy']}")
    return 0
