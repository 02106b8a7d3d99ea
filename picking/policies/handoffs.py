"""Every place a decision is handed to the scripted heuristic (``picking.policies.heuristic``), in one module.

A learned policy's greedy decision (:class:`DecisionHandoffs`, hybrid SAC's decision fields):

* ``heuristic_after_failures``: after that many failed actions in a row, every other decision;
* ``heuristic_candidates``: the heuristic's candidate poses, for the critic to rank (source
  ``heuristic_pose`` when one is chosen: the critic decided, the heuristic proposed);
* ``heuristic_when_stuck``: when nothing on the objects passes the checks (with ``heuristic_grasp_floor``
  the policy leaves its grasp if Phi_1 gives it less than ``stuck_grasp_floor``);
* ``unlikely_grasps_after: heuristic``: when the chosen grasp is still unlikely to hold.

Training (:class:`TrainingHandoffs`, ``TrainConfig``): the epsilon-greedy exploration steps (paper,
appendix) and, with ``heuristic_fallback``, a learner action that validation rejects.

An action the heuristic chose has source ``heuristic`` and, for a handoff, ``why`` says why. Adding a
handoff is a method here and a decision field in the policy's configuration (``DECISION_FIELDS``), which
``--decisions networks`` switches off.
"""

from __future__ import annotations

import numpy as np

from picking.policies.heuristic import HeuristicPolicy
from picking.primitives import Action


class DecisionHandoffs:
    """The handoffs of a greedy decision; the heuristic exists only when one of them is switched on."""

    def __init__(self, config, validator, seed: int = 0):
        self.config = config  # a HybridSACConfig: read at each call, so a changed field applies at once
        self.validator = validator
        wanted = config.heuristic_candidates or config.heuristic_after_failures or config.heuristic_when_stuck
        self.heuristic = HeuristicPolicy(validator, seed=seed) if wanted and validator is not None else None

    def reset(self, seed: int) -> None:
        if self.heuristic is not None:
            self.heuristic.reset(seed)

    def after_failures(self, observation, failures_in_a_row: int, step: int, grasp_only: bool) -> Action | None:
        """The heuristic's action on every other decision from ``heuristic_after_failures`` failures in a row
        on (the policy and it take turns), else None."""
        n = self.config.heuristic_after_failures
        if not n or self.heuristic is None or failures_in_a_row < n or (failures_in_a_row - n) % 2:
            return None
        action = self.heuristic.act(observation, step, grasp_only)
        action.why = f"{failures_in_a_row} failed actions in a row"
        return action

    def candidate_poses(self, observation, grasp_only: bool, memory) -> list[tuple]:
        """``heuristic_candidates``: the heuristic's unchecked candidate poses at pixels the episode's
        ``memory`` (an ``EpisodeMemory``) has not tried in this scene, as (primitive, normalized params
        (N, |a|), pixels (N, 2))."""
        if not self.config.heuristic_candidates or self.heuristic is None or observation is None:
            return []
        proposals = []
        for prim, a, w in self.heuristic.candidates(observation, grasp_only):
            w = np.asarray(w)
            fresh = ~memory.tried_mask(prim, w[:, 0], w[:, 1]) if len(w) else np.zeros(0, bool)
            if fresh.any():
                proposals.append((prim, np.asarray(a, np.float64)[fresh], w[fresh]))
        return proposals

    def when_stuck(self, observation, grasp_only: bool, preferred: np.ndarray | None) -> Action | None:
        """``heuristic_when_stuck``: nothing on the objects (``preferred`` pixels) passed the checks; the
        decision would otherwise take the best feasible pixel, bare floor as a rule (a grasp of nothing, beside
        a last cube in a corner). The heuristic's wall and corner searches choose instead. None when its action
        fails the exact check (its searches found nothing either): the networks' answer stands then, so a
        decision the heuristic cannot help with is the networks' own (before 2026-12-25 its refused action ran,
        and the episode went on from another refused action than the networks-only one)."""
        stuck = preferred is not None and preferred.any() and self.heuristic is not None
        if not (stuck and self.config.heuristic_when_stuck):
            return None
        action = self.heuristic.act(observation, 0, grasp_only)
        if self.validator.first_feasible([action], observation.heightmap) is None:
            return None
        action.why = "nothing on the objects passed the checks"
        return action

    def for_unlikely_grasp(self, observation, grasp_only: bool) -> Action | None:
        """``unlikely_grasps_after: heuristic``: the heuristic's action in place of a grasp the critic search
        chose although it is below ``grasp_success_floor`` (no likelier grasp passed the checks): its grasp
        along an object's principal axis or its shift off the wall. None when there is no heuristic or mask,
        or when its action fails the exact check (the policy's grasp stands then)."""
        if self.config.unlikely_grasps_after != "heuristic":
            return None
        if self.heuristic is None or getattr(observation, "mask", None) is None:  # the heuristic reads the mask
            return None
        action = self.heuristic.act(observation, 0, grasp_only)
        if self.validator.first_feasible([action], observation.heightmap) is None:
            return None
        action.why = f"the likeliest feasible grasp holds with p < {self.config.grasp_success_floor:g} by Phi_1"
        return action


class TrainingHandoffs:
    """The training worker's heuristic: its epsilon-greedy exploration steps and, with ``fallback``
    (``TrainConfig.heuristic_fallback``), the action that replaces a learner action validation rejects.
    ``noise`` and ``random_yaw_share`` randomize it for exploration (``HeuristicPolicy``)."""

    def __init__(self, validator, seed: int, noise: float, random_yaw_share: float, fallback: bool):
        self.validator = validator
        self.heuristic = HeuristicPolicy(validator, seed=seed, noise=noise, random_yaw_share=random_yaw_share)
        self.fallback = fallback

    def reset(self, seed: int) -> None:
        self.heuristic.reset(seed)

    def explore(self, observation) -> Action:
        """An exploration step (the worker drew it with probability epsilon)."""
        return self.heuristic.act(observation)

    def replace_rejected(self, action: Action, observation) -> Action | None:
        """The heuristic's action when ``fallback`` is on and ``action`` fails the exact check, else None. The
        exact check is cached, so the env's own check of the same action costs nothing."""
        if not self.fallback or self.validator.check(action, observation.heightmap).feasible:
            return None
        return self.heuristic.act(observation)
