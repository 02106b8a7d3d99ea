"""A bin session on the real cell, with the environment's shape (``reset``/``step``, ``station``,
``validator``) so ``picking-cli run`` and the recorder drive it as they drive the simulation.

What a real cell cannot tell is estimated from the camera: the objects left are the connected blobs of the
change-detection mask (against an empty-bin reference heightmap), a shift is effective when the mask
changed, and a grasp succeeded when the hand stayed open after the lift, as in simulation.

``dry_run``: perceive, decide and validate; nothing moves (the arm is not even sent to the observation
pose), so a session is one decision. ``ask``: called before every action with its description; "no" skips
it (counted as a failure), :class:`StopSession` from it ends the session. The episode is counted and
stopped as everywhere else (:mod:`picking.episode`): a refused or skipped grasp counts as a grasp that did
not hold, and the action cap applies.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from picking.action_space import Primitive
from picking.episode import EpisodeTally
from picking.execution import Executor
from picking.perception import Observation, make_observation
from picking.primitives import SHIFT_MOVED_CELLS, Action
from picking.robot import HAND_OPEN
from picking.scenario import Scenario
from picking.validation import Validator

OBSERVATION_TOLERANCE = 0.02  # m: farther than this from the observation pose, a dry run says so
MIN_OBJECT_CELLS = 8  # 2 cm^2: smaller mask blobs are noise (edge pixels), the smallest object covers ~50


class StopSession(Exception):
    """The operator ended the session (``ask`` raised it)."""


class HardwareSession:
    def __init__(self, scenario: Scenario, station, reference: np.ndarray, dry_run: bool = False,
                 ask: Callable[[str], bool] | None = None, observer=None, log=print):
        self.scenario, self.station, self.reference = scenario, station, reference
        self.dry_run, self.ask, self.log = dry_run, ask, log
        self.validator = Validator(scenario)
        self.executor = Executor(station, teleport=False, observer=observer)
        self.observation: Observation | None = None
        self.tally: EpisodeTally | None = None  # this session's counters and stopping rules

    def capture(self) -> Observation:
        frame = self.station.capture()
        return make_observation(frame, self.station.intrinsics(), self.station.X_W_source_bin, self.reference)

    def objects_left(self, observation: Observation) -> int:
        """Connected blobs of the object mask: the camera's estimate of the objects in the source bin."""
        _, _, stats, _ = cv2.connectedComponentsWithStats(observation.mask.astype(np.uint8))
        return int(np.count_nonzero(stats[1:, cv2.CC_STAT_AREA] >= MIN_OBJECT_CELLS))

    def _to_observation_pose(self) -> None:
        st = self.station
        if self.dry_run:
            off = np.linalg.norm(st.tcp_pose().translation() - st.X_WT_observation.translation())
            if off > OBSERVATION_TOLERANCE:
                self.log(f"dry run: the arm is {100 * off:.0f} cm from the observation pose; capturing from here")
            return
        self.executor.go_to(st.q_observation, st.X_WT_observation, HAND_OPEN)

    def reset(self, seed: int) -> tuple[Observation, dict]:
        self._to_observation_pose()
        self.observation = self.capture()
        n = self.objects_left(self.observation)
        self.tally = EpisodeTally.for_scene(seed, n, self.scenario.episode)
        return self.observation, {**self.tally.counters(), "objects_left": n}

    def step(self, action: Action) -> tuple[Observation, float, bool, bool, dict]:
        before = self.observation
        validation = self.validator.check(action, before.heightmap)
        executed, outcome, reason = False, None, validation.reason
        if validation.feasible and self.dry_run:
            reason = "dry run: validated, not executed"
        elif validation.feasible and self.ask is not None and not self.ask(f"execute {action.describe()}?"):
            reason = "skipped by the operator"
        elif validation.feasible:
            outcome = self.executor.run(validation.plan, validation.joint_path[0])
            if outcome.success:
                self.executor.place_in_second_bin()
            self._to_observation_pose()
            self.observation = self.capture()
            executed = True
        success = bool(outcome and outcome.success)
        effective = bool(executed and action.primitive == Primitive.SHIFT
                         and np.count_nonzero(self.observation.mask != before.mask) >= SHIFT_MOVED_CELLS)
        left = self.objects_left(self.observation)
        failed = self.tally.record(action.primitive.name.lower(), success, effective, objects_left=left,
                                   source=action.source, feasible=validation.feasible)
        terminated = self.tally.terminated
        truncated = not terminated and (self.dry_run or self.tally.truncated)
        info = {**self.tally.counters(), "step": self.tally.actions - 1, "primitive": action.primitive.name.lower(),
                "feasible": validation.feasible, "executed": executed, "reason": reason, "success": success,
                "effective": effective, "failed": failed, "objects_left": left, "held": None,
                "contact": bool(outcome and outcome.contact), "width": outcome.width if outcome else None,
                "plan": validation.plan}
        return self.observation, float(success), terminated, truncated, info

    def feasible_mask(self, primitive: Primitive, params_map: np.ndarray,
                      observation: Observation | None = None) -> np.ndarray:
        from picking.action_space import HEIGHTMAP_SHAPE

        obs = observation or self.observation
        params = np.asarray(params_map)
        if params.ndim == 3:
            params = params.reshape(params.shape[0], -1).T
        return self.validator.batch_feasible(primitive, params, obs.heightmap).reshape(HEIGHTMAP_SHAPE)
