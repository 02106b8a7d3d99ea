"""The hybrid SAC learner in the shape the training loop drives (see picking/training.py, ``Learner``):
act / add / update / state / replay / export. The algorithm itself is in ``algorithm.py``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from picking.primitives import Action

from .algorithm import HybridSAC, save_policy
from .configuration import HybridSACConfig
from .policy import feasibility_masks, preferred_pixels
from .replay import ReplayMemory


class HybridSACLearner:
    algo = "hybrid_sac"

    def __init__(self, config: HybridSACConfig, validator, seed: int = 0):
        self.config = config
        self.validator = validator
        self.agent = HybridSAC(config)
        self.replay = ReplayMemory(config.replay_capacity, config.heightmap_shape)
        self.rng = np.random.default_rng(seed)
        self.last_q_maps: dict = {}

    # -- acting (also in env workers, with weights from the learner) -------------------------------
    def act(self, obs, env_step: int, episode_step: int, explore: bool) -> Action:
        t = 0  # receding horizon: act with Phi_0, which looks one step ahead
        maps = self.agent.predict_maps(obs.heightmap, t=t, keep_embedding=True)  # one network pass per step
        _, masks = feasibility_masks(self.agent, self.validator, obs.heightmap, t,
                                     preferred=preferred_pixels(self.agent, obs), maps=maps)
        decision = self.agent.act(obs.heightmap, masks, t=t, greedy=not explore, maps=maps)
        self.last_q_maps = decision.q_maps
        return Action(decision.primitive, decision.row, decision.col, decision.params,
                      q_value=decision.q_value, source="policy")

    def actor_weights(self) -> dict:
        return {k: v.detach().cpu().clone() for k, v in self.agent.networks.state_dict().items()}

    def load_actor_weights(self, weights: dict) -> None:
        self.agent.networks.load_state_dict(weights)

    # -- learning ------------------------------------------------------------------------------------
    def add_transition(self, transition: dict) -> None:
        self.replay.add(transition["heightmap"], transition["primitive"], transition["pixel"],
                        transition["params"], transition["reward"], transition["next_heightmap"],
                        transition["done"], transition["step"])

    def ready(self) -> bool:
        return len(self.replay) >= self.config.batch_size

    def update(self) -> dict[str, float]:
        if not self.ready():
            return {}
        batch = self.replay.sample(self.config.batch_size, balanced=self.config.balanced_sampling, rng=self.rng)
        return self.agent.update(batch)

    # -- state ---------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"agent": self.agent.state_dict(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.agent.load_state_dict(state["agent"])
        self.rng.bit_generator.state = state["rng"]

    def save_replay(self, path: Path) -> None:
        self.replay.save(path)

    def load_replay(self, path: Path) -> None:
        self.replay = ReplayMemory.load(path, capacity=self.config.replay_capacity)

    def export_policy(self, path: Path, metadata: dict | None = None) -> None:
        """The shipped policy, weights stored as float16 (half the size; loading casts them back)."""
        save_policy(path, self.agent, metadata, dtype=torch.float16)
