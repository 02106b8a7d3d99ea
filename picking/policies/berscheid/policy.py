"""The Berscheid baseline's greedy policy for evaluation and bin sessions, and its file loader."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from picking.action_space import Primitive
from picking.primitives import Action

from ..episode_memory import EpisodeMemory
from .configuration import BerscheidConfig
from .decision import POLICY_FORMAT, VERSION, _Scorer
from .model import BerscheidNetworks


# ---------------------------------------------------------------------- greedy policy
class BerscheidPolicy:
    """Greedy Berscheid policy from an exported checkpoint dict (see :meth:`BerscheidLearner.export_policy`)."""

    name = "berscheid"

    def __init__(self, validator, checkpoint: dict[str, Any], seed: int = 0, decisions: dict[str, Any] | None = None):
        """``decisions`` overrides the file's decision fields (``configuration.DECISION_FIELDS``)."""
        if not isinstance(checkpoint, dict) or checkpoint.get("format") != POLICY_FORMAT:
            found = checkpoint.get("format") if isinstance(checkpoint, dict) else type(checkpoint).__name__
            raise ValueError(f"not a {POLICY_FORMAT} checkpoint (format {found!r})")
        if int(checkpoint.get("version", -1)) > VERSION:
            raise ValueError(f"{POLICY_FORMAT} version {checkpoint.get('version')}; this code reads up to {VERSION}")
        try:
            config = BerscheidConfig.from_dict({**checkpoint["config"], **(decisions or {}), "device": "cpu"})
            self._scorer = _Scorer(config, validator, seed)
            nets = checkpoint["networks"]
            self._scorer.networks.grasp.load_state_dict(nets["grasp"])
            self._scorer.networks.shift.load_state_dict(nets["shift"])
        except (KeyError, TypeError, RuntimeError) as exc:
            raise ValueError(f"{POLICY_FORMAT} checkpoint does not fit this code: {exc}") from exc
        self._scorer.networks.eval()
        self.config = config
        self.metadata = dict(checkpoint.get("metadata", {}))
        # The generic rules (ours): tabu and failed-pose memory, as hybrid SAC's greedy decision has them.
        rules = config.tabu or config.failed_pose_memory
        self.memory = EpisodeMemory(tabu=True, failed_poses=config.failed_pose_memory) if rules else None

    @property
    def last_q_maps(self) -> dict[Primitive, np.ndarray]:
        return self._scorer.last_q_maps

    @property
    def networks(self) -> BerscheidNetworks:
        return self._scorer.networks

    def reset(self, seed: int) -> None:
        self._scorer.generator.manual_seed(int(seed))
        if self.memory is not None:
            self.memory.reset()

    def act(self, obs, step: int = 0, grasp_only: bool = False) -> Action:
        if self.memory is None:
            return self._scorer.decide(obs, None, grasp_only)
        mask = getattr(obs, "mask", None)
        self.memory.observe(mask)
        self.memory.note_scene(obs.heightmap)
        action = self._scorer.decide(obs, None, grasp_only, memory=self.memory)
        self.memory.chose(action, mask)
        return self.memory.remember(action) if self.config.tabu else action


def load_berscheid_policy(path: str | os.PathLike, validator, seed: int = 0) -> BerscheidPolicy:
    """A :class:`BerscheidPolicy` from a file of :meth:`BerscheidLearner.export_policy`; ValueError naming
    the file when it is not one (a one-line PolicyFileError from the one reader of every policy file,
    picking/policies/loading.py; FileNotFoundError when there is no file)."""
    from picking.policies.loading import building, read_checkpoint

    data = read_checkpoint(path, POLICY_FORMAT, required=("config", "networks"), max_version=VERSION)
    with building(path, POLICY_FORMAT):
        return BerscheidPolicy(validator, data, seed)
