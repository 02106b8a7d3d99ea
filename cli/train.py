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

# Older names of generated flags, kept working.
ALIASES = {"checkpoint_every_s": ("--checkpoint-every",), "warmup_steps": ("--warmup",)}


def _config_flags(p: argparse.ArgumentParser) -> None:
    """One flag per TrainConfig field, generated from its declaration (type, default, range, doc line), so
    that a new field is a flag without a line here. Only flags given override the file and the defaults."""
    import typing

    from picking.training import TrainConfig

    hints = typing.get_type_hints(TrainConfig)
    defaults = TrainConfig()
    for f in dataclasses.fields(TrainConfig):
        if "doc" not in f.metadata:
            continue
        tp = hints[f.name]
        base = next((a for a in typing.get_args(tp) if a is not type(None)), tp)  # X | None -> X
        meta, default = f.metadata, getattr(defaults, f.name)
        low, high = meta["low"], meta["high"]
        bounds = "" if low is None and high is None else \
            f"; {low if low is not None else ''}..{high if high is not None else ''}"
        extra = {}
        if f.name == "algo":  # the registry is the one table of algorithms
            bounds = "; " + "; ".join(f"{a.name}: {a.doc}" for a in ALGORITHMS.values())
            extra["choices"] = tuple(ALGORITHMS)
        shown = "none" if default is None else (f"{default:g}" if isinstance(default, float) else default)
        names = ("--" + f.name.replace("_", "-"), *ALIASES.get(f.name, ()))
        kwargs = {"dest": f.name, "default": argparse.SUPPRESS, "help": f"{meta['doc']} (default: {shown}{bounds})",
                  **extra}
        if base is bool:
            p.add_argument(*names, action=argparse.BooleanOptionalAction, **kwargs)
        else:
            p.add_argument(*names, type=base, metavar={int: "N", float: "X"}.get(base, "TEXT"), **kwargs)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="run folder, e.g. runs/hybrid (checkpoints, metrics, policy.pt)")
    p.add_argument("--config", default=None, help="YAML file of TrainConfig fields and a policy: section (configs/)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one field after the file and the flags, e.g. steps=500 or policy.alpha_lr=1e-3 "
                        "(repeatable; the value is read as YAML)")
    p.add_argument("--print-config", action="store_true", help="print the resolved configuration and exit")
    _config_flags(p)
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
    for f in dataclasses.fields(TrainConfig):
        if hasattr(args, f.name):  # given on the command line (the generated flags' dest is the field)
            values[f.name] = getattr(args, f.name)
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
    if trainer.out_of_time():
        print(f"picking-cli train: {args.out} has spent its wall-time budget ({config.max_minutes:g} min; it ran "
              f"{trainer.wall_s / 60:.1f} min); nothing to do. Give a larger --max-minutes to go on.", file=sys.stderr)
        return 0
    if trainer.env_steps >= config.steps:
        print(f"picking-cli train: {args.out} is at env step {trainer.env_steps}, --steps is {config.steps}; "
              "nothing to do. Give a larger --steps to go on.", file=sys.stderr)
        return 0
    summary = trainer.train()
    print(json.dumps(summary) if args.json else
          f"trained {summary['env_steps']} env steps"
          + (f" after {summary['demonstration_env_steps']} of the heuristic's demonstrations and "
             f"{summary['pretrain_updates']} updates on them alone" if summary["demonstration_env_steps"] else "")
          + f", {summary['updates']} updates in {summary['wall_s']} s; policy: {summary['policy']}")
    return 0
