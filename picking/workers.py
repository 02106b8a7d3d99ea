"""What plays episodes for training: the learner interface, the factory of both algorithms' learners, and
the env worker (a Ray actor, or in-process) that plays epsilon-greedy between the heuristic and the
learner and hands back transitions."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from picking.episode import training_episode_seed
from picking.perception import bootstrap_masks
from picking.primitives import Action


class Learner(Protocol):
    algo: str

    config: Any  # the algorithm's hyperparameters; config.epsilon(env_step) is the exploration schedule

    def act(self, obs, env_step: int, episode_step: int, explore: bool) -> Action: ...
    def actor_weights(self) -> dict: ...
    def load_actor_weights(self, weights: dict) -> None: ...
    def add_transition(self, transition: dict) -> None: ...
    def update(self) -> dict[str, float]: ...
    def state_dict(self) -> dict[str, Any]: ...
    def load_state_dict(self, state: dict[str, Any]) -> None: ...
    def save_replay(self, path: Path) -> None: ...
    def load_replay(self, path: Path) -> None: ...
    def export_policy(self, path: Path, metadata: dict | None = None) -> None: ...


def make_learner(algo: str, validator, seed: int, batch_size: int | None = None,
                 policy: dict | None = None) -> Learner:
    """The learner of ``algo`` (a name in :data:`picking.policies.registry.ALGORITHMS`); ``policy`` overrides
    fields of its config (``TrainConfig.policy``)."""
    from picking.policies import registry

    return registry.get(algo).learner(validator, seed, batch_size, policy)


class EnvWorker:
    """Plays episodes in its own environment; run as a Ray actor (or in-process for tests)."""

    def __init__(self, scene, algo: str, worker_id: int, seed: int, heuristic_noise: float,
                 learner: Learner | None = None, heuristic_random_yaw: float = 0.0,
                 heuristic_fallback: bool = False, policy: dict | None = None):
        """``scene``: a scene name or file, or the Scenario itself (a cluster's worker may not have the file).
        ``learner``: act with this learner itself (in-process training) instead of a copy.
        ``heuristic_fallback``: see :class:`TrainConfig`."""
        torch.set_num_threads(1)
        # Ray starts its workers niced; the simulation is this run's main work, so undo that.
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, 0, 0)
        from picking.env import PickingEnv
        from picking.policies.handoffs import TrainingHandoffs

        self.env = PickingEnv(scene, mode="train")
        self.learner = learner if learner is not None else make_learner(algo, self.env.validator, seed, policy=policy)
        self.handoffs = TrainingHandoffs(self.env.validator, seed + 7919 * worker_id, heuristic_noise,
                                         heuristic_random_yaw, heuristic_fallback)
        self.worker_id = worker_id
        self.seed = seed
        self.rng = np.random.default_rng(seed + 104729 * (worker_id + 1))
        self.episode = 0
        self.obs = None
        self.episode_step = 0

    def set_state(self, episode: int, rng_state: dict | None) -> None:
        """Resume: continue with the next episode seed and the saved exploration RNG."""
        self.episode = episode
        if rng_state is not None:
            self.rng.bit_generator.state = rng_state

    def get_state(self) -> dict:
        return {"episode": self.episode, "rng": self.rng.bit_generator.state}

    def _episode_seed(self) -> int:
        return training_episode_seed(self.seed, self.worker_id, self.episode)

    def run(self, weights: dict | None, n_steps: int, env_step: int, finish_episode: bool = False) -> dict:
        """Plays ``n_steps`` env steps (and on to the end of the episode with ``finish_episode``)."""
        if weights is not None:
            self.learner.load_actor_weights(weights)
        transitions, episodes = [], []
        k = 0
        while k < n_steps or (finish_episode and self.obs is not None):
            if self.obs is None:
                self.obs, _ = self.env.reset(self._episode_seed())
                self.handoffs.reset(self._episode_seed())
                if hasattr(self.learner, "reset_episode"):
                    self.learner.reset_episode(self._episode_seed())
                self.episode_step = 0
            use_heuristic = self.rng.uniform() < self.learner.config.epsilon(env_step + k)
            learner_rejected = False
            learner_primitive = None  # what the learner chose, when it chose (the heuristic may run instead)
            if use_heuristic:
                action = self.handoffs.explore(self.obs)
            else:
                action = self.learner.act(self.obs, env_step + k, self.episode_step, explore=True)
                if action.source != "heuristic":  # not a decision the policy handed to the heuristic
                    learner_primitive = int(action.primitive)
                replaced = self.handoffs.replace_rejected(action, self.obs)
                if replaced is not None:
                    learner_rejected, action = True, replaced
            next_obs, reward, terminated, truncated, info = self.env.step(action)
            transitions.append({
                "heightmap": self.obs.heightmap, "primitive": int(action.primitive), "pixel": (action.row, action.col),
                "params": np.asarray(action.params, np.float32), "reward": reward,
                "next_heightmap": next_obs.heightmap, "done": bool(terminated), "step": self.episode_step,
                "source": action.source, "feasible": info["feasible"], "effective": bool(info["effective"]),
                "next_mask": bootstrap_masks(next_obs.mask),
                "episode": self.worker_id * 1_000_000 + self.episode, "learner_rejected": learner_rejected,
                "learner_primitive": learner_primitive,
            })
            self.obs = next_obs
            self.episode_step += 1
            if terminated or truncated:
                episodes.append({k2: info[k2] for k2 in ("objects", "objects_left", "actions", "grasps",
                                                         "successful_grasps", "shifts")} | {"completed": terminated})
                self.obs = None
                self.episode += 1
            k += 1
        return {"transitions": transitions, "episodes": episodes, "state": self.get_state()}
