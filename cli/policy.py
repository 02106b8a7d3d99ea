"""`picking-cli policy`: what a policy file holds (algorithm, size, decision rules, training metadata), or,
with ``--out``, a copy whose own rules are other ones (``--decisions``, ``--set policy.FIELD=VALUE``): the same
networks, so `run`, `eval` and the tables decide with those rules without flags.

    picking-cli policy models/policies/demos-24k.pt
    picking-cli policy models/policies/demos-24k.pt --set policy.unlikely_grasps_after=heuristic --out my.pt
"""

from __future__ import annotations

import argparse
import json
import sys

from .arguments import add_decision_arguments, decision_overrides


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("policy", help="a policy file written by `picking-cli train`")
    add_decision_arguments(p)
    p.add_argument("--out", help="write the copy here (atomically); without it, only show the file")


def main(args: argparse.Namespace) -> int:
    from picking.policies import registry, resolve_policy_file

    path = resolve_policy_file(args.policy)  # a file, or a shipped policy by name (default, berscheid)
    if args.out:
        settings = registry.write_with_decisions(path, args.out, args.decisions,
                                                 decision_overrides(args.policy_set))
        print(f"{args.out}: {path}'s networks, deciding with {json.dumps(settings, sort_keys=True)}")
        return 0
    if args.decisions != "shipped" or args.policy_set:
        print("picking-cli policy: --decisions and --set need --out (the file itself is never changed)", file=sys.stderr)
        return 2
    checkpoint, algorithm = registry.read_policy_file(path, required=("config", "networks"))
    _, fields, _ = algorithm.decisions()
    config = checkpoint["config"]
    parameters = sum(t.numel() for t in checkpoint["networks"].values() if hasattr(t, "numel"))
    print(json.dumps({"file": str(path), "algorithm": algorithm.name, "version": checkpoint.get("version"),
                      "parameters": parameters,
                      "decision_rules": {k: config[k] for k in fields if k in config},
                      "metadata": checkpoint.get("metadata", {})}, indent=1, sort_keys=True, default=str))
    return 0
