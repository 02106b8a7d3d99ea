"""Every learned algorithm in one table: its command-line name, the format marker of its files, and how to
build its learner and its policy. Adding an algorithm is its own package under ``picking/policies/`` and
one entry here; training (``--algo``), policy loading and the CLI read the table.

The entries import their packages only when used, so reading the names costs nothing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any


@dataclasses.dataclass(frozen=True)
class Algorithm:
    name: str  # `picking-cli train --algo NAME`
    doc: str  # one line for the CLI's help
    files: Callable[[], tuple[str, int]]  # -> (format marker of its policy files, newest version read)
    learner: Callable[..., Any]  # (validator, seed, batch_size, overrides) -> a workers.Learner
    policy: Callable[..., Any]  # (checked checkpoint, validator, seed, decision overrides) -> a Policy
    config: Callable[..., Any]  # (seed, batch_size, overrides, source) -> the learner's config dataclass
    decisions: Callable[[], tuple[type, tuple[str, ...], dict[str, dict]]]  # -> (config class, decision fields, modes)


def _hybrid_sac_files() -> tuple[str, int]:
    from picking.policies.hybrid_sac.algorithm import POLICY_FORMAT, VERSION

    return POLICY_FORMAT, VERSION


def _hybrid_sac_learner(validator, seed: int, batch_size: int | None, overrides: dict | None = None):
    from picking.policies.hybrid_sac.learner import HybridSACLearner

    return HybridSACLearner(_hybrid_sac_config(seed, batch_size, overrides), validator, seed=seed)


def _hybrid_sac_config(seed: int, batch_size: int | None, overrides: dict | None = None, source: str = "policy"):
    from picking.policies.hybrid_sac.configuration import HybridSACConfig

    return _config(HybridSACConfig, {"seed": seed} | ({"batch_size": batch_size} if batch_size else {}),
                   overrides, source)


def _config(cls: type, base: dict, overrides: dict | None, source: str):
    """``cls`` from ``base`` and the user's ``overrides``, strictly: a field that does not exist or a value of
    the wrong type is a ConfigError naming it (``policy.<field>``)."""
    from picking.typed_yaml import build

    return build(cls, base | dict(overrides or {}), source, "policy.")


def _hybrid_sac_policy(checkpoint: dict, validator, seed: int, decisions: dict | None = None):
    from picking.policies.hybrid_sac.policy import HybridSACPolicy

    return HybridSACPolicy.from_checkpoint(checkpoint, validator, seed, decisions)


def _hybrid_sac_decisions():
    from picking.policies.hybrid_sac.configuration import DECISION_FIELDS, DECISION_MODES, HybridSACConfig

    return HybridSACConfig, DECISION_FIELDS, DECISION_MODES


def _berscheid_files() -> tuple[str, int]:
    from picking.policies.berscheid.decision import POLICY_FORMAT, VERSION

    return POLICY_FORMAT, VERSION


def _berscheid_learner(validator, seed: int, batch_size: int | None, overrides: dict | None = None):
    from picking.policies.berscheid import BerscheidLearner

    return BerscheidLearner(_berscheid_config(seed, batch_size, overrides), validator, seed)


def _berscheid_config(seed: int, batch_size: int | None, overrides: dict | None = None, source: str = "policy"):
    from picking.policies.berscheid import BerscheidConfig

    # A smaller batch (tests) also lowers how many grasps and shifts the memory needs before updating.
    small = {"batch_size": batch_size, "min_grasps": batch_size, "min_shifts": batch_size} if batch_size else {}
    return _config(BerscheidConfig, small, overrides, source)


def _berscheid_policy(checkpoint: dict, validator, seed: int, decisions: dict | None = None):
    from picking.policies.berscheid.policy import BerscheidPolicy

    return BerscheidPolicy(validator, checkpoint, seed, decisions)


def _berscheid_decisions():
    from picking.policies.berscheid.configuration import DECISION_FIELDS, DECISION_MODES, BerscheidConfig

    return BerscheidConfig, DECISION_FIELDS, DECISION_MODES


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("hybrid_sac", "the paper's hybrid SAC", _hybrid_sac_files, _hybrid_sac_learner, _hybrid_sac_policy,
              _hybrid_sac_config, _hybrid_sac_decisions),
    Algorithm("berscheid", "the Berscheid et al. 2019 baseline", _berscheid_files, _berscheid_learner,
              _berscheid_policy, _berscheid_config, _berscheid_decisions),
)}


def get(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algo {name!r}; choose one of {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def by_format(fmt: str) -> Algorithm:
    """The algorithm whose policy files carry the format marker ``fmt``."""
    for algorithm in ALGORITHMS.values():
        if algorithm.files()[0] == fmt:
            return algorithm
    raise ValueError(f"no algorithm writes {fmt!r} files")


def policy_formats() -> tuple[str, ...]:
    return tuple(a.files()[0] for a in ALGORITHMS.values())


DECISION_MODES = ("shipped", "networks", "paper")


def decision_overrides(algorithm: Algorithm, mode: str, overrides: dict | None, source: str) -> dict:
    """The config fields a policy file of ``algorithm`` decides with under ``--decisions mode`` and the user's
    ``--set policy.FIELD=VALUE`` (``overrides``, applied last), checked: only decision fields, each of its
    declared type and range (a one-line ConfigError naming ``source`` and the field)."""
    from picking.typed_yaml import ConfigError, build

    cls, fields, modes = algorithm.decisions()
    if mode not in modes:
        raise ConfigError(f"{source}: --decisions {mode!r}; choose one of {', '.join(modes)}")
    overrides = dict(overrides or {})
    for name in overrides:
        if name not in fields:
            raise ConfigError(f"{source}: policy.{name} is not a decision field of {algorithm.name} policies; "
                              f"--set can change: {', '.join('policy.' + f for f in fields)}")
    values = {**modes[mode], **overrides}
    build(cls, values, source, "policy.")  # types and ranges, as a config file's fields are checked
    return values


def load_any_policy(path, env, seed: int = 0, decisions: str = "shipped",
                    overrides: dict | None = None):
    """The policy stored in ``path``, acting through ``env.validator`` (feasibility masks; None is
    allowed for checking a file), deciding as ``decisions`` says with the decision fields of ``overrides``
    (:func:`decision_overrides`)."""
    from picking.policies.loading import building

    checkpoint, algorithm = read_policy_file(path)
    settings = decision_overrides(algorithm, decisions, overrides, str(path))
    with building(path, checkpoint["format"]):
        return algorithm.policy(checkpoint, env.validator, seed, settings)


def read_policy_file(path, required: tuple[str, ...] = ()) -> tuple[dict, Algorithm]:
    """The checked checkpoint of any policy file and the algorithm that wrote it (its format marker and a
    version that algorithm reads); PolicyFileError naming the file otherwise."""
    from pathlib import Path

    from picking.policies.loading import read_checkpoint, read_checkpoint_version

    path = Path(path)
    checkpoint = read_checkpoint(path, policy_formats(), required=required)
    algorithm = by_format(checkpoint["format"])
    return read_checkpoint_version(path, checkpoint, algorithm.files()[1]), algorithm


def write_with_decisions(path, out, decisions: str = "shipped", overrides: dict | None = None) -> dict:
    """Writes to ``out`` (atomically) a copy of the policy file ``path`` that decides, with no flags, as
    ``--decisions decisions --set ...`` (``overrides``) makes it decide: the same networks, the decision
    fields in its config changed, and in its metadata ``decisions_from`` (the source file's name and
    SHA-256, the fields set). Returns the fields set. Raises PolicyFileError / ConfigError naming the file."""
    import hashlib
    from pathlib import Path

    from picking import atomic
    from picking.policies.loading import building

    path = Path(path)
    checkpoint, algorithm = read_policy_file(path, required=("config", "networks"))
    settings = decision_overrides(algorithm, decisions, overrides, str(path))
    config = {**checkpoint["config"], **settings}
    with building(path, checkpoint["format"]):
        algorithm.decisions()[0].from_dict(config)  # the copy must load: every field of its type and range
    metadata = {**checkpoint.get("metadata", {}), "decisions_from": {
        # hashed here, not through picking.provenance.policy_digest: provenance imports picking.policies
        "file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "set": dict(settings)}}
    atomic.torch_save({**checkpoint, "config": config, "metadata": metadata}, out)
    return settings
