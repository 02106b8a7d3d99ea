"""The hybrid SAC policy acting in the environment: Q-maps and action maps from the networks, infeasible
pixels masked by the validator's batch check, then the best primitive and pixel (paper, Inference).

Only the highest-Q pixels are checked (``candidates`` per primitive): the argmax over feasible pixels is
the same as masking the whole map, at a fraction of the cost.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from picking.action_space import Primitive
from picking.primitives import Action

from .algorithm import HybridSAC, load_policy
from .configuration import HybridSACConfig

CANDIDATES = 48  # top-Q pixels per primitive given to the batch feasibility check


def feasibility_masks(agent: HybridSAC, validator, heightmap: np.ndarray, t: int,
                      grasp_only: bool = False, candidates: int = CANDIDATES) -> tuple[dict, dict]:
    """Greedy maps of step network ``t`` and {Primitive: (H, W) bool} masks: True where a top-Q pixel's
    own parameters pass the batch check (everything else False)."""
    maps = agent.predict_maps(heightmap, t=t)
    masks = {}
    for p in (Primitive.GRASP, Primitive.SHIFT):
        q = maps[p]["q"][0].numpy()
        mask = np.zeros(q.shape, bool)
        if not (grasp_only and p == Primitive.SHIFT):
            flat = np.argsort(-q.ravel())[:candidates]
            pixels = np.stack(np.unravel_index(flat, q.shape), 1)
            params = maps[p]["action"][0].numpy()[:, pixels[:, 0], pixels[:, 1]].T
            ok = validator.batch_feasible(p, params, heightmap, pixels)
            mask[pixels[ok, 0], pixels[ok, 1]] = True
        masks[p] = mask
    return maps, masks


class HybridSACPolicy:
    """``act(observation, step, grasp_only)`` for evaluation and bin sessions (greedy)."""

    name = "hybrid_sac"

    def __init__(self, agent: HybridSAC, validator, seed: int = 0, step_network: int = 0):
        self.agent = agent
        self.validator = validator
        self.step_network = step_network  # receding horizon: always one step of look-ahead (Phi_0)
        self.last_q_maps: dict[Primitive, np.ndarray] = {}
        self.reset(seed)

    @classmethod
    def from_checkpoint(cls, checkpoint: dict[str, Any], validator, seed: int = 0) -> "HybridSACPolicy":
        config = HybridSACConfig.from_dict({**checkpoint["config"], "use_bf16": None, "device": "cpu"})
        agent = HybridSAC(config)
        agent.networks.load_state_dict(checkpoint["networks"])
        agent.networks.eval()
        return cls(agent, validator, seed)

    @classmethod
    def from_file(cls, path, validator, seed: int = 0) -> "HybridSACPolicy":
        return cls(load_policy(path), validator, seed)

    def reset(self, seed: int) -> None:
        self.agent.act_generator.manual_seed(int(seed))

    def act(self, observation, step: int = 0, grasp_only: bool = False) -> Action:
        # Grasp-only (paper, appendix): the last step network, which values the grasp of this step alone.
        t = self.agent.horizon - 1 if grasp_only else self.step_network
        _, masks = feasibility_masks(self.agent, self.validator, observation.heightmap, t, grasp_only)
        if grasp_only and not masks[Primitive.GRASP].any():
            masks[Primitive.GRASP][:] = True  # nothing feasible: still answer with the best grasp
        decision = self.agent.act(observation.heightmap, masks, t=t, greedy=True)
        self.last_q_maps = decision.q_maps
        return Action(decision.primitive, decision.row, decision.col, decision.params,
                      q_value=decision.q_value, source="policy")
