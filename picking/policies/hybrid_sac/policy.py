"""The hybrid SAC policy acting in the environment: Q-maps and action maps from the networks, infeasible
pixels masked by the validator's batch check, then the best primitive and pixel (paper, Inference).

Only the highest-Q pixels are checked (``candidates`` per primitive): the argmax over feasible pixels is
the same as masking the whole map, at a fraction of the cost.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from picking import action_space as A
from picking.action_space import Primitive
from picking.primitives import Action

from .algorithm import HybridSAC, load_policy
from .model import FCN
from .configuration import HybridSACConfig

CANDIDATES = 48  # top-Q pixels per primitive given to the batch feasibility check
EXACT_CHECKS = 24  # best batch-feasible candidates given to the exact check, in order of Q
SEARCH_PIXELS = 8  # distinct high-Q pixels per primitive for the orientation search
UNCHANGED_M = 0.002  # m: a heightmap that moved less than this everywhere is the same scene
REPEAT_CELLS = 2  # cells (L1) around an action already tried in the same scene that are skipped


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
        self._tried: list[tuple[Primitive, int, int]] = []
        self._last_height: np.ndarray | None = None

    def _untried(self, heightmap: np.ndarray, ranked: list) -> list:
        """Drops candidates next to actions already tried in this very scene. An unchanged heightmap means
        the last action achieved nothing; a greedy policy would repeat it until the episode ends."""
        if self._last_height is None or np.abs(heightmap[3] - self._last_height).max() > UNCHANGED_M:
            self._tried = []
        self._last_height = heightmap[3].copy()
        fresh = [c for c in ranked if all(c[1] != p or abs(c[2] - r) + abs(c[3] - col) > REPEAT_CELLS
                                          for p, r, col in self._tried)]
        return fresh or ranked

    def _remember(self, action: Action) -> Action:
        self._tried.append((action.primitive, action.row, action.col))
        return action

    def act(self, observation, step: int = 0, grasp_only: bool = False) -> Action:
        # Grasp-only (paper, appendix): the last step network, which values the grasp of this step alone.
        t = self.agent.horizon - 1 if grasp_only else self.step_network
        heightmap = observation.heightmap
        maps, masks = feasibility_masks(self.agent, self.validator, heightmap, t, grasp_only)
        if not any(m.any() for m in masks.values()):  # no high-Q pixel is feasible: check the whole map
            maps, masks = feasibility_masks(self.agent, self.validator, heightmap, t, grasp_only,
                                            candidates=heightmap.shape[-2] * heightmap.shape[-1])
        ranked = []  # (q, primitive, row, col) of every pixel that passed the batch check
        self.last_q_maps = {}
        for p, mask in masks.items():
            q = maps[p]["q"][0].numpy()
            self.last_q_maps[p] = np.where(mask, q, -np.inf)
            ranked += [(float(q[r, c]), p, int(r), int(c)) for r, c in np.argwhere(mask)]
        ranked.sort(key=lambda item: -item[0])
        ranked = self._untried(heightmap, ranked)
        if not ranked:  # nothing passes the batch check: answer with the best grasp anyway
            q = maps[Primitive.GRASP]["q"][0].numpy()
            r, c = np.unravel_index(int(np.argmax(q)), q.shape)
            ranked = [(float(q[r, c]), Primitive.GRASP, int(r), int(c))]
        # The best candidates in turn through the exact check (IK + collision queries, as the env will do),
        # so a greedy policy does not repeat an action the arm cannot reach.
        first = None
        for q_value, p, r, c in ranked[:EXACT_CHECKS]:
            action = Action(p, r, c, maps[p]["action"][0, :, r, c].numpy().astype(np.float64), q_value=q_value,
                            source="policy")
            first = first or action
            if self.validator.check(action, heightmap).feasible:
                return self._remember(action)
        # None of the actor's own poses is reachable there: search orientations at the best pixels (paper,
        # Exploration Heuristics: "searching feasible orientations for a given translation") and take the
        # feasible one the critic values most.
        return self._remember(self._orientation_search(heightmap, t, ranked, grasp_only) or first)

    @torch.no_grad()
    def _orientation_search(self, heightmap: np.ndarray, t: int, ranked: list, grasp_only: bool) -> Action | None:
        pixels_by_primitive: dict[Primitive, list[tuple[int, int]]] = {}
        for _, p, r, c in ranked:
            chosen = pixels_by_primitive.setdefault(p, [])
            if len(chosen) < SEARCH_PIXELS and all(abs(r - r2) + abs(c - c2) > 3 for r2, c2 in chosen):
                chosen.append((r, c))
        x = self.agent._heightmaps(heightmap)
        candidates = []  # (q, primitive, row, col, params)
        for p, pixels in pixels_by_primitive.items():
            if grasp_only and p == Primitive.SHIFT:
                continue
            fcn = self.agent.networks.fcn(t, p)
            with self.agent._autocast():
                emb = fcn.embed(x)
                mean, _ = fcn.actor_points(FCN.gather(emb, torch.tensor([pixels])))
            base = torch.tanh(mean.float()).numpy()
            params, where = [], []
            for (r, c), a in zip(pixels, base):
                for variant in _orientation_variants(p, a):
                    params.append(variant)
                    where.append((r, c))
            params, where = np.array(params), np.array(where)
            ok = self.validator.batch_feasible(p, params, heightmap, where)
            if not ok.any():
                continue
            params, where = params[ok], where[ok]
            with self.agent._autocast():
                points = FCN.gather(emb, torch.tensor(where[None]))
                q = self.agent.networks.q_value(t, fcn.critic_points(points, torch.tensor(params, dtype=torch.float32)))
            candidates += [(float(v), p, int(rc[0]), int(rc[1]), a) for v, rc, a in zip(q.numpy(), where, params)]
        candidates.sort(key=lambda item: -item[0])
        for q_value, p, r, c, a in candidates[:EXACT_CHECKS]:
            action = Action(p, r, c, a.astype(np.float64), q_value=q_value, source="policy")
            if self.validator.check(action, heightmap).feasible:
                return action
        return None


def _orientation_variants(primitive: Primitive, normalized: np.ndarray) -> list[np.ndarray]:
    """The actor's parameters with other tilts and yaws (normalized), the actor's own first."""
    physical = A.denormalize(primitive, normalized)
    yaw_i, (roll_i, pitch_i) = A.YAW_INDEX[primitive], A.ROLL_PITCH_INDEX[primitive]
    out = [np.asarray(normalized, dtype=np.float64)]
    for d_yaw in (0.0, np.pi / 4, -np.pi / 4, np.pi / 2):
        for pitch in np.radians([0, 15, -15, 30, -30]):
            v = physical.copy()
            yaw, roll, pitch_w = A.wrap_yaw(v[yaw_i] + d_yaw, v[roll_i] if roll_i is not None else 0.0, pitch)
            v[yaw_i], v[pitch_i] = yaw, pitch_w
            if roll_i is not None:
                v[roll_i] = roll
            out.append(A.normalize(primitive, v))
    return out
