"""Learner and greedy policy of the Berscheid et al. (IROS 2019) shift-and-grasp baseline.

Read top to bottom:

1. **Scores.** The grasp network gives a success probability per pixel and (yaw, width) class, the shift
   network a predicted grasp improvement per pixel and push direction (:mod:`.model`).
2. **Decision** (:meth:`BerscheidLearner.act`, :meth:`BerscheidPolicy.act`): the best *feasible* grasp
   (candidates in score order, pixels of the object mask first with ``act_on_objects``, through
   :meth:`Validator.batch_feasible`, then the exact check of the first few); if its probability is below
   ``grasp_threshold`` (and shifting is allowed) the best feasible shift instead. While exploring, with
   probability epsilon (linear schedule) a uniformly random feasible action (at object-mask pixels when
   there are any), otherwise one of the ``explore_top_k`` best.
3. **Rewards** (:meth:`BerscheidLearner.add`): a grasp's reward is its success (0/1); a shift's is
   ``max_window P_grasp(s') - max_window P_grasp(s)`` in [-1, 1], the change of the highest grasp
   probability within +-``shift_window`` cells of the shift pixel, computed with the current grasp
   network before and after the shift (their code: ``probend - probstart`` around the push pose). With
   ``shift_reward_feasible_only`` the max runs over batch-feasible grasps only. A shift that validation
   rejected (nothing moved) gets 0.
4. **Update** (:meth:`BerscheidLearner.update`): one Adam step of the grasp network (BCE of the logit at
   the executed pixel and class against the reward) on a batch with half successes and half failures,
   and one of the shift network (MSE of tanh output vs the shift reward; half positive, half non-positive
   rewards), each on a randomly mirrored copy of the batch (classes remapped).

Files: :meth:`export_policy` writes ``{"format": "picking.berscheid", "version": 1, "config", "networks",
"metadata"}``; :func:`load_berscheid_policy` reads it back into a :class:`BerscheidPolicy`.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from picking import atomic
from picking.action_space import Primitive
from picking.primitives import Action

from ..numerics import adam as _adam
from .configuration import BerscheidConfig
from .decision import POLICY_FORMAT, PRIMITIVES, VERSION, _Scorer
from .replay import BerscheidReplay


# ---------------------------------------------------------------------- learner
class BerscheidLearner(_Scorer):
    """Networks, optimizers, replay memory and update rule of the baseline (see the module docstring)."""

    name = "berscheid"

    def __init__(self, config: BerscheidConfig | None = None, validator=None, seed: int = 0):
        config = config or BerscheidConfig()
        super().__init__(config, validator, seed)
        self.seed = int(seed)
        self.grasp_optimizer = _adam(self.networks.grasp.parameters(), config.lr, config.weight_decay)
        self.shift_optimizer = _adam(self.networks.shift.parameters(), config.lr, config.weight_decay)
        self.replay = BerscheidReplay(config.replay_capacity)
        self.num_updates = 0
        self.num_grasp_updates = 0
        self.num_shift_updates = 0
        self.num_added = 0
        self.last_reward: float | None = None
        self._flip_tables = {
            (fr, fc): {p: torch.as_tensor(self.actions.transform_classes(p, fr, fc)) for p in PRIMITIVES}
            for fr in (False, True) for fc in (False, True)
        }

    # ----- acting and storing
    def epsilon(self, env_step: int) -> float:
        return self.config.epsilon(env_step)

    def act(self, obs, env_step: int = 0, episode_step: int = 0, explore: bool = True,
            grasp_only: bool = False) -> Action:
        """Epsilon-greedy (uniform random feasible action) / top-k while exploring, else greedy.
        ``episode_step`` is not used by this method (the baseline is myopic)."""
        if not explore:
            return self.decide(obs, None, grasp_only)
        return self.decide(obs, self.epsilon(env_step), grasp_only, top_k=max(1, self.config.explore_top_k))

    def add(self, obs, action: Action, reward: float, next_obs, done: bool, info: dict | None = None) -> None:
        """Stores one transition. Grasps keep the env reward (success 0/1); a shift's reward is computed
        here with the grasp network (0 when validation rejected it, since nothing moved)."""
        info = info or {}
        primitive = Primitive(action.primitive)
        cls = self.actions.class_of(primitive, action.params)
        if primitive == Primitive.GRASP:
            r = float(reward)
        elif info.get("feasible", True) is False:
            r = 0.0
        else:
            r = self.shift_reward(obs.heightmap, next_obs.heightmap, action.row, action.col)
        self.replay.add(obs.heightmap, primitive, action.row, action.col, cls, action.params, r, done)
        self.num_added += 1
        self.last_reward = r

    def add_transition(self, transition: dict) -> None:
        """The training loop's form of :meth:`add` (a dict of arrays, see picking/training.py)."""
        from types import SimpleNamespace

        action = Action(Primitive(transition["primitive"]), int(transition["pixel"][0]), int(transition["pixel"][1]),
                        np.asarray(transition["params"]))
        self.add(SimpleNamespace(heightmap=transition["heightmap"]), action, transition["reward"],
                 SimpleNamespace(heightmap=transition["next_heightmap"]), transition["done"],
                 {"feasible": transition.get("feasible", True)})

    # ----- learning
    def _sample(self, primitive: Primitive) -> np.ndarray | None:
        cfg = self.config
        idx = self.replay.indices(primitive)
        need = cfg.min_grasps if primitive == Primitive.GRASP else cfg.min_shifts
        if len(idx) < max(need, 1):
            return None
        b = cfg.batch_size
        reward = self.replay.reward[idx]
        positive = reward > 0.5 if primitive == Primitive.GRASP else reward > 0.0
        pos, neg = idx[positive], idx[~positive]
        draw = lambda pool, n: pool[torch.randint(len(pool), (n,), generator=self.generator).numpy()]
        if cfg.balanced_sampling and len(pos) and len(neg):
            half = b // 2
            return np.concatenate([draw(pos, half), draw(neg, b - half)])
        return draw(idx, b)

    def _batch(self, idx: np.ndarray, primitive: Primitive):
        x = torch.as_tensor(self.replay.heightmaps(idx))
        pixel = torch.as_tensor(self.replay.pixel[idx]).clone()
        cls = torch.as_tensor(self.replay.cls[idx]).clone()
        if self.config.flip_augmentation:
            h, w = x.shape[-2:]
            flips = torch.randint(2, (len(idx), 2), generator=self.generator).bool()
            for i, (fr, fc) in enumerate(flips.tolist()):
                dims = [d for d, f in ((1, fr), (2, fc)) if f]
                if dims:
                    x[i] = torch.flip(x[i], dims)
                if fr:
                    pixel[i, 0] = h - 1 - pixel[i, 0]
                if fc:
                    pixel[i, 1] = w - 1 - pixel[i, 1]
                cls[i] = self._flip_tables[(fr, fc)][primitive][cls[i]]
        x = x.to(self.device)
        if self.config.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        target = torch.as_tensor(self.replay.reward[idx]).to(self.device)
        return x, pixel.to(self.device), cls.to(self.device), target

    def _step(self, primitive: Primitive, idx: np.ndarray) -> dict[str, float]:
        net = self.networks.grasp if primitive == Primitive.GRASP else self.networks.shift
        optimizer = self.grasp_optimizer if primitive == Primitive.GRASP else self.shift_optimizer
        x, pixel, cls, target = self._batch(idx, primitive)
        net.train()
        optimizer.zero_grad(set_to_none=True)
        with self._autocast():
            out = net(x)  # (B, K, H, W)
        b = torch.arange(out.shape[0], device=out.device)
        raw = out[b, cls, pixel[:, 0], pixel[:, 1]].float()
        name = "grasp" if primitive == Primitive.GRASP else "shift"
        metrics: dict[str, float] = {}
        if primitive == Primitive.GRASP:
            loss = F.binary_cross_entropy_with_logits(raw, target)
            prob = torch.sigmoid(raw.detach())
            metrics[f"{name}/accuracy"] = float(((prob > 0.5) == (target > 0.5)).float().mean())
            metrics[f"{name}/prediction"] = float(prob.mean())
        else:
            value = torch.tanh(raw)
            loss = F.mse_loss(value, target)
            metrics[f"{name}/prediction"] = float(value.detach().mean())
        loss.backward()
        optimizer.step()
        metrics[f"{name}/loss"] = float(loss.detach())
        metrics[f"{name}/target"] = float(target.mean())
        return metrics

    def update(self) -> dict[str, float]:
        """One gradient step of the grasp network (and of the shift network once it has data). Returns
        {} until ``min_grasps`` grasp transitions are stored."""
        grasp_idx = self._sample(Primitive.GRASP)
        if grasp_idx is None:
            return {}
        metrics = self._step(Primitive.GRASP, grasp_idx)
        self.num_grasp_updates += 1
        shift_idx = self._sample(Primitive.SHIFT)
        if shift_idx is not None:
            metrics.update(self._step(Primitive.SHIFT, shift_idx))
            self.num_shift_updates += 1
        self.num_updates += 1
        metrics["num_updates"] = float(self.num_updates)
        metrics["replay/size"] = float(len(self.replay))
        return metrics

    # ----- weights for env workers (picking/training.py)
    def actor_weights(self) -> dict:
        return {k: v.detach().cpu().clone() for k, v in self.networks.state_dict().items()}

    def load_actor_weights(self, weights: dict) -> None:
        self.networks.load_state_dict(weights)

    # ----- state
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimizers, counters and RNG state; tensors and plain values only."""
        return {
            "config": self.config.to_dict(),
            "seed": self.seed,
            "networks": self.networks.state_dict(),
            "grasp_optimizer": self.grasp_optimizer.state_dict(),
            "shift_optimizer": self.shift_optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "num_updates": int(self.num_updates),
            "num_grasp_updates": int(self.num_grasp_updates),
            "num_shift_updates": int(self.num_shift_updates),
            "num_added": int(self.num_added),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.networks.load_state_dict(state["networks"])
        self.grasp_optimizer.load_state_dict(state["grasp_optimizer"])
        self.shift_optimizer.load_state_dict(state["shift_optimizer"])
        self.generator.set_state(state["generator"])
        self.num_updates = int(state["num_updates"])
        self.num_grasp_updates = int(state.get("num_grasp_updates", 0))
        self.num_shift_updates = int(state.get("num_shift_updates", 0))
        self.num_added = int(state.get("num_added", 0))

    def save_replay(self, path: str | os.PathLike) -> None:
        self.replay.save(path)

    def load_replay(self, path: str | os.PathLike) -> None:
        self.replay.load(path)

    def export_policy(self, path: str | os.PathLike, metadata: dict[str, Any] | None = None) -> None:
        """The networks for inference, atomically: {"format", "version", "config", "networks", "metadata"}."""
        atomic.torch_save({
            "format": POLICY_FORMAT,
            "version": VERSION,
            "config": self.config.to_dict(),
            "networks": {"grasp": self.networks.grasp.state_dict(), "shift": self.networks.shift.state_dict()},
            "metadata": {"num_updates": int(self.num_updates), "num_added": int(self.num_added),
                         "seed": self.seed, **dict(metadata or {})},
        }, path)
