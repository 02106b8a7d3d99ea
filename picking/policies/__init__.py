"""Policies that choose a primitive, a pixel and its parameters from a heightmap.

Every policy has ``name``, ``reset(seed)`` and ``act(observation, step=0, grasp_only=False) -> Action``;
learned ones also leave their last Q-maps in ``last_q_maps`` ({Primitive: (60, 80) array}) for viewers;
one with a ``full_maps`` flag computes them whole only when it is set (else NaN where it did not look).
:func:`make_policy` turns a command-line name or a policy file into one; :func:`check_policy` checks one
without an environment.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from picking.perception import Observation
from picking.primitives import Action
from picking.scenario import MODELS_DIR

BUILTIN = ("heuristic", "random")
DEFAULT_POLICY = MODELS_DIR / "policies" / "default.pt"


class Policy(Protocol):
    name: str

    def reset(self, seed: int) -> None: ...

    def act(self, observation: Observation, step: int = 0, grasp_only: bool = False) -> Action: ...


def make_policy(spec: str | Path, env, seed: int = 0, warm_up: bool = False, decisions: str = "shipped",
                overrides: dict | None = None) -> Policy:
    """``heuristic``, ``random``, or a policy file written by ``picking-cli train`` (hybrid SAC or the
    Berscheid baseline, told apart by the format marker inside). ``warm_up``: run the policy's networks once
    at the shapes its decisions use (where it has a ``warm_up``), so that no decision pays for building
    kernels; what a controller does at start. ``decisions`` (``shipped``, ``networks``, ``paper``) and
    ``overrides`` ({decision field: value}) change how a policy file decides, not its weights
    (:func:`picking.policies.registry.decision_overrides`); a built-in policy takes neither."""
    policy = _make_policy(spec, env, seed, decisions, overrides)
    if warm_up and hasattr(policy, "warm_up"):
        policy.warm_up()
    return policy


def _make_policy(spec: str | Path, env, seed: int, decisions: str = "shipped", overrides: dict | None = None) -> Policy:
    from picking.policies.heuristic import HeuristicPolicy, RandomPolicy

    if str(spec) in BUILTIN and (decisions != "shipped" or overrides):
        from picking.typed_yaml import ConfigError

        what = f"--decisions {decisions}" if decisions != "shipped" else f"--set policy.{next(iter(overrides))}"
        raise ConfigError(f"{what}: applies to a policy file; {spec!r} is a built-in policy with one way to decide")
    if str(spec) == "heuristic":
        return HeuristicPolicy(env.validator, seed=seed)
    if str(spec) == "random":
        return RandomPolicy(seed=seed)
    from picking.policies.loading import PolicyFileMissing
    from picking.policies.registry import load_any_policy

    path = resolve_policy_file(spec)
    if not path.is_file():
        shipped = ", ".join(shipped_policies())
        raise PolicyFileMissing(f"{path}: no such policy file (or use one of: {', '.join(BUILTIN)}; or a "
                                f"shipped policy by name: {shipped})")
    return load_any_policy(path, env, seed=seed, decisions=decisions, overrides=overrides)


def shipped_policies() -> list[str]:
    """Names of the policy files that ship with the package (models/policies/NAME.pt)."""
    return sorted(p.stem for p in (MODELS_DIR / "policies").glob("*.pt"))


def resolve_policy_file(spec: str | Path) -> Path:
    """A policy file's path: ``spec`` itself where that is a file, else the shipped policy of that name
    (``default``, ``berscheid``: models/policies/NAME.pt, found in the installed package too)."""
    path = Path(spec)
    if not path.is_file() and path.suffix == "" and path.name == str(spec) and path.name in shipped_policies():
        return MODELS_DIR / "policies" / f"{path.name}.pt"
    return path


def check_policy(spec: str | Path, decisions: str = "shipped", overrides: dict | None = None) -> None:
    """Raises what :func:`make_policy` would (FileNotFoundError, or a one-line PolicyFileError naming the
    file) without an environment: reads the file and builds its networks. For checking a command's input
    before starting workers or opening output files."""
    import types

    if str(spec) in BUILTIN and decisions == "shipped" and not overrides:
        return
    make_policy(spec, types.SimpleNamespace(validator=None), seed=0, decisions=decisions, overrides=overrides)
