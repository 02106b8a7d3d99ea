"""The hybrid SAC learner in the shape the training loop drives (see picking/training.py, ``Learner``):
act / add / update / state / replay / export. The algorithm itself is in ``algorithm.py``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from picking.primitives import Action

from .algorithm import HybridSAC
from .configuration import HybridSACConfig
from .files import save_policy
from .model import squashed_gaussian
from .policy import HybridSACPolicy, preferred_pixels
from .replay import ReplayMemory
from .search import CANDIDATES, feasibility_masks, ranked_feasible


class HybridSACLearner:
    algo = "hybrid_sac"

    def __init__(self, config: HybridSACConfig, validator, seed: int = 0):
        self.config = config
        self.validator = validator
        self.agent = HybridSAC(config)
        self.replay = ReplayMemory(config.replay_capacity, config.heightmap_shape)
        self.rng = np.random.default_rng(seed)
        self.policy = HybridSACPolicy(self.agent, validator, seed=seed)  # the greedy decision, shared
        self.last_q_maps: dict = {}
        self.last_exploration: dict = {}
        self.demonstrations: ReplayMemory | None = None  # ours: the heuristic's collected episodes, kept apart
        self.demo_share = 0.0

    # -- acting (also in env workers, with weights from the learner) -------------------------------
    def reset_episode(self, seed: int) -> None:
        """A new episode: the greedy decision's tabu list and tie-breaking start afresh."""
        self.policy.reset(seed)

    def act(self, obs, env_step: int, episode_step: int, explore: bool) -> Action:
        """Greedy: the evaluation policy's decision. Exploring: the actor's Gaussian sampled at the best
        ranked pixels, each sample through the batch and exact checks (paper: infeasible attempts are
        discarded before they run), the first that passes runs; when none does, the greedy decision."""
        if not explore:
            return self.policy.act(obs)
        t = 0  # receding horizon: act with Phi_0, which looks one step ahead
        cfg = self.config
        preferred = preferred_pixels(self.agent, obs)
        # The masks hold the CANDIDATES best-ranked pixels, preferred ones first: with that many preferred
        # pixels the heads need to run there only (the unvalidated path's argmax needs every pixel).
        sparse = (cfg.validate_exploration and not self.policy.full_maps and preferred is not None
                  and int(preferred.sum()) >= CANDIDATES)
        maps = self.agent.predict_maps(obs.heightmap, t=t, keep_embedding=True,  # one network pass per step
                                       pixels=np.argwhere(preferred) if sparse else None)
        _, masks = feasibility_masks(self.agent, self.validator, obs.heightmap, t, preferred=preferred, maps=maps)
        if not cfg.validate_exploration:  # masks for the mean only, the sample never checked
            decision = self.agent.act(obs.heightmap, masks, t=t, greedy=False, maps=maps)
            self.last_q_maps = decision.q_maps
            return Action(decision.primitive, decision.row, decision.col, decision.params,
                          q_value=decision.q_value, source="actor")
        self.policy.memory.note_scene(obs.heightmap)
        # The greedy decision's ranking (object pixels first, then by Q), tabu pixels skipped.
        ranked = [item for item in ranked_feasible(maps, masks, preferred)
                  if not self.policy.memory.was_tried(item[1], item[2], item[3])]
        self.last_q_maps = {p: maps[p]["q"][0].numpy() for p in maps}
        self.last_exploration = {"sampled": 0, "exact_checks": 0, "fallback": False}
        for _, p, r, c in ranked[: cfg.exploration_pixels]:
            mean = maps[p]["mean"][0, :, r, c].expand(cfg.exploration_samples, -1)
            log_std = maps[p]["log_std"][0, :, r, c].expand(cfg.exploration_samples, -1)
            params, _ = squashed_gaussian(mean, log_std, False, self.agent.act_generator)
            params = params.numpy().astype(np.float64)
            self.last_exploration["sampled"] += len(params)
            where = np.repeat(np.array([[r, c]]), len(params), axis=0)
            ok = np.asarray(self.validator.batch_feasible(p, params, obs.heightmap, where), bool)
            attempts = [Action(p, r, c, a, source="actor") for a in params[ok]]  # the actor's samples
            chosen = self.validator.first_feasible(attempts, obs.heightmap)
            # candidates gone through (the reachability map skips the exact check of some)
            self.last_exploration["exact_checks"] += next(
                (k + 1 for k, a in enumerate(attempts) if a is chosen), len(attempts))
            if chosen is not None:
                return self.policy.memory.remember(chosen)
        self.last_exploration["fallback"] = True
        return self.policy.act(obs)

    def actor_weights(self) -> dict:
        return {k: v.detach().cpu().clone() for k, v in self.agent.networks.state_dict().items()}

    def load_actor_weights(self, weights: dict) -> None:
        self.agent.networks.load_state_dict(weights)

    # -- learning ------------------------------------------------------------------------------------
    def add_transition(self, transition: dict) -> None:
        self.replay.add(transition["heightmap"], transition["primitive"], transition["pixel"],
                        transition["params"], transition["reward"], transition["next_heightmap"],
                        transition["done"], transition["step"], next_masks=transition.get("next_mask"),
                        episode=transition.get("episode", -1), effective=transition.get("effective", False),
                        demo=transition.get("source") == "heuristic")

    def add_demonstrations(self, memory: ReplayMemory, share: float) -> None:
        """Ours (RLPD-style): ``memory`` (picking.collect's heuristic episodes) stays beside the online replay
        for the whole run; each mini-batch draws ``share`` of its rows from it (all of them while the online
        memory is smaller than a batch, as in pretraining). Its transitions count as demonstrations
        (``demo``: the behaviour-cloning term's rows)."""
        memory.demo[: len(memory)] = True
        self.demonstrations, self.demo_share = memory, float(share)

    def ready(self) -> bool:
        b = self.config.batch_size
        return len(self.replay) >= b or (self.demonstrations is not None and len(self.demonstrations) >= b)

    def update(self) -> dict[str, float]:
        if not self.ready():
            return {}
        cfg = self.config
        sample = {"balanced": cfg.balanced_sampling, "rng": self.rng,
                  "shift_share": cfg.shift_share if cfg.balance_per_primitive else None}
        if self.demonstrations is None:
            return self.agent.update(self.replay.sample(cfg.batch_size, **sample))
        online_ready = len(self.replay) >= cfg.batch_size
        n_demo = int(round(self.demo_share * cfg.batch_size)) if online_ready else cfg.batch_size
        parts = [memory.sample(n, **sample) for memory, n in
                 ((self.demonstrations, n_demo), (self.replay, cfg.batch_size - n_demo)) if n > 0]
        return self.agent.update(ReplayMemory.merge_batches(parts))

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
