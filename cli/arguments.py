"""argparse types shared by the commands (argparse names the option in its error)."""

from __future__ import annotations

import argparse


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0 (NaN and infinity refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value < float("inf"):  # false for NaN too
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def share(text: str) -> float:
    """A number in [0, 1] (NaN refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= 1.0:  # false for NaN too
        raise argparse.ArgumentTypeError(f"must lie in [0, 1], got {text}")
    return value


def add_decision_arguments(p: argparse.ArgumentParser) -> None:
    """``--decisions`` and ``--set policy.FIELD=VALUE``: how a policy file decides, without copying it."""
    from picking.policies.registry import DECISION_MODES

    p.add_argument("--decisions", choices=DECISION_MODES, default="shipped",
                   help="how a policy file decides: shipped (its own rules), networks (nothing taken from the "
                        "heuristic), paper (argmax over the feasible Q-maps); default: shipped")
    p.add_argument("--set", action="append", default=[], metavar="policy.FIELD=VALUE", dest="policy_set",
                   help="override one decision field of the policy file, e.g. policy.tabu=false (repeatable; "
                        "applied after --decisions)")


def decision_overrides(items: list[str]) -> dict:
    """{FIELD: value} of ``--set policy.FIELD=VALUE`` items (values parsed as YAML); ConfigError when malformed."""
    from picking import typed_yaml

    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.startswith("policy.") or key == "policy.":
            raise typed_yaml.ConfigError(f"--set {item!r}: expected policy.FIELD=VALUE, e.g. policy.tabu=false")
        out[key.removeprefix("policy.")] = typed_yaml.parse_yaml(text, f"--set {key}")
    return out
