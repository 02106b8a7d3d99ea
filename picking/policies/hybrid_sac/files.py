"""Hybrid SAC files: the policy file (networks + config, for evaluation and sessions) and the training
state (networks, optimizers, alphas, generators), both written atomically and read with
``torch.load(..., weights_only=True)``."""

from __future__ import annotations

import os
from typing import Any

import torch

from picking import atomic

from .algorithm import POLICY_FORMAT, TRAINING_FORMAT, VERSION, HybridSAC
from .configuration import HybridSACConfig


def _load_checkpoint(path: str | os.PathLike, fmt: str, required: tuple[str, ...]) -> dict[str, Any]:
    """The one reader of every policy file (picking/policies/loading.py): weights_only, format, version,
    required keys, finite weights; a one-line PolicyFileError (a ValueError) naming ``path``."""
    from picking.policies.loading import read_checkpoint

    return read_checkpoint(path, fmt, required=required, max_version=VERSION)


def save_policy(path: str | os.PathLike, agent: HybridSAC, metadata: dict[str, Any] | None = None,
                dtype: torch.dtype | None = None) -> None:
    """Writes the networks (inference only) atomically: {"format", "version", "config", "networks", "metadata"}.

    ``metadata`` must hold only plain values (str, int, float, bool, None, lists, dicts) so that it loads
    with ``weights_only=True``.
    """
    atomic.torch_save(
        {
            "format": POLICY_FORMAT,
            "version": VERSION,
            "config": agent.config.to_dict(),
            "networks": {k: (v.to(dtype) if dtype is not None and v.is_floating_point() else v)
                         for k, v in agent.networks.state_dict().items()},
            "metadata": dict(metadata or {}),
        },
        path,
    )


def load_policy(path: str | os.PathLike, use_bf16: bool | None = None, device: str = "cpu") -> HybridSAC:
    """A :class:`HybridSAC` with the saved networks, ready for ``act``. Raises ValueError naming ``path``
    when the file is not a hybrid SAC policy. ``use_bf16`` (None: auto for this machine) and ``device``
    replace the saved values. The checkpoint's metadata is on ``agent.metadata``."""
    from picking.policies.loading import building

    data = _load_checkpoint(path, POLICY_FORMAT, ("config", "networks"))
    with building(path, POLICY_FORMAT):
        config = HybridSACConfig.from_dict({**data["config"], "use_bf16": use_bf16, "device": device})
        agent = HybridSAC(config)
        agent.networks.load_state_dict(data["networks"])
    if agent.target_networks is not None:
        agent.target_networks.load_state_dict(agent.networks.state_dict())
    agent.networks.eval()
    agent.metadata = data.get("metadata", {})
    return agent


def save_training_state(path: str | os.PathLike, agent: HybridSAC, metadata: dict[str, Any] | None = None) -> None:
    """Writes ``agent.state_dict()`` (networks, optimizers, alpha, RNGs, counters) atomically for resuming."""
    atomic.torch_save(
        {"format": TRAINING_FORMAT, "version": VERSION, "state": agent.state_dict(), "metadata": dict(metadata or {})},
        path,
    )


def load_training_state(path: str | os.PathLike, agent: HybridSAC | None = None) -> HybridSAC:
    """Restores a file of :func:`save_training_state` into ``agent`` (or a new learner from its config)."""
    data = _load_checkpoint(path, TRAINING_FORMAT, ("state",))
    try:
        if agent is None:
            agent = HybridSAC(HybridSACConfig.from_dict(data["state"]["config"]))
        agent.load_state_dict(data["state"])
    except (TypeError, ValueError, RuntimeError, KeyError) as exc:
        raise ValueError(f"{path} holds a {TRAINING_FORMAT} checkpoint that does not fit this learner: {exc}") from exc
    agent.metadata = data.get("metadata", {})
    return agent
