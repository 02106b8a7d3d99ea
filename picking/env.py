"""The environment the policies act in, Gymnasium-style, over the simulated station.

``reset(seed)`` -> (observation, info); ``step(action)`` -> (observation, reward, terminated, truncated,
info). Reward is 1 for a successful grasp, else 0. An episode terminates when the source bin is empty and
is truncated after ``episode.max_consecutive_failures`` failed actions in a row, or at the action cap
(``episode.max_actions_per_object`` x the objects at the start). A failed action is a grasp that holds
nothing, a shift that moves nothing, or any action that validation rejects (which never moves the robot).

``mode="train"`` removes a grasped object from the scene; ``mode="session"`` carries it to the second bin.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from picking.action_space import HEIGHTMAP_SHAPE, Primitive
from picking.episode import EpisodeTally
from picking.execution import Executor
from picking.perception import Intrinsics, Observation, add_depth_noise, make_observation
from picking.primitives import SHIFT_MOVED_CELLS, Action
from picking.robot import HAND_OPEN
from picking.scenario import Scenario, load_scenario
from picking.station import PickingStation, make_station
from picking.validation import Validator


class PickingEnv:
    def __init__(self, scenario: Scenario | str, mode: str = "train", teleport: bool = True,
                 observer: Callable[[PickingStation], None] | None = None):
        if mode not in ("train", "session"):
            raise ValueError(f"mode must be 'train' or 'session', got {mode!r}")
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.mode = mode
        self.station = make_station(self.scenario)
        self.validator = Validator(self.scenario)
        self.executor = Executor(self.station, teleport=teleport, observer=observer)
        self.intrinsics = Intrinsics.from_depth_camera(self.station.depth_camera)
        self._noise_rng = np.random.default_rng(0)
        self.reference = self._empty_bin_heightmap()
        self.observation: Observation | None = None
        self.tally: EpisodeTally | None = None  # this episode's counters and stopping rules

    def _empty_bin_heightmap(self) -> np.ndarray:
        st = self.station
        st.diagram.SetDefaultContext(st.context)
        st.set_arm(st.q_observation, width=HAND_OPEN)
        for obj in st.objects:
            st.park(obj)
        return self.capture(against_empty_bin=False).heightmap

    def capture(self, against_empty_bin: bool = True) -> Observation:
        """Renders the wrist camera at the current state and builds the heightmap and its object mask (the
        change against the empty bin's heightmap; without it, before that heightmap exists, no mask)."""
        raw = self.station.capture()
        raw["depth"] = add_depth_noise(raw["depth"], self.scenario.camera.noise, self._noise_rng)
        reference = self.reference if against_empty_bin else None
        return make_observation(raw, self.intrinsics, self.station.X_W_source_bin, reference)

    # ----------------------------------------------------------------- episode bookkeeping
    def objects_left(self) -> int:
        return sum(self.station.in_source_bin(o) for o in self.station.active_objects())

    def reset(self, seed: int) -> tuple[Observation, dict]:
        self._noise_rng = np.random.default_rng(seed + 1_000_003)
        stats = self.station.reset(seed)
        self.observation = self.capture()
        n = self.objects_left()
        self.tally = EpisodeTally.for_scene(seed, n, self.scenario.episode)
        info = {**self.tally.counters(), "objects_left": n, "reset": stats}
        return self.observation, info

    def step(self, action: Action) -> tuple[Observation, float, bool, bool, dict]:
        if self.observation is None:
            raise RuntimeError("call reset(seed) before step()")
        t_start = time.perf_counter()
        before = self.observation
        validation = self.validator.check(action, before.heightmap)
        timings = {"validate_ms": validation.ms}
        success, effective, outcome = False, False, None
        if validation.feasible:
            t_exec = time.perf_counter()
            outcome = self.executor.run(validation.plan, validation.joint_path[0])
            success = outcome.success
            if success:
                self._dispose_held(outcome.held)
            self._return_to_observation()
            self.station.settle(max_time=0.5)
            timings["execute_s"] = time.perf_counter() - t_exec
            timings["simulated_s"] = outcome.simulated_s
        t_cap = time.perf_counter()
        self.observation = self.capture()
        timings["capture_ms"] = 1e3 * (time.perf_counter() - t_cap)
        if action.primitive == Primitive.SHIFT and validation.feasible:
            changed = int(np.count_nonzero(self.observation.mask != before.mask))
            effective = changed >= SHIFT_MOVED_CELLS
        left = self.objects_left()
        failed = self.tally.record(action.primitive.name.lower(), success, effective, objects_left=left,
                                   source=action.source, feasible=validation.feasible)
        terminated, truncated = self.tally.terminated, self.tally.truncated
        timings["step_s"] = time.perf_counter() - t_start
        info = {
            **self.tally.counters(), "step": self.tally.actions - 1, "primitive": action.primitive.name.lower(),
            "feasible": validation.feasible, "reason": validation.reason, "success": success,
            "effective": effective, "failed": failed, "objects_left": left,
            "held": outcome.held if outcome else None, "contact": outcome.contact if outcome else False,
            "width": outcome.width if outcome else None, "plan": validation.plan, "timings": timings,
        }
        return self.observation, float(success), terminated, truncated, info

    def _dispose_held(self, name: str | None) -> None:
        st = self.station
        if self.mode == "session":
            self.executor.place_in_second_bin()
            return
        for obj in st.active_objects():
            if obj.body_name == name:
                st.park(obj)
        st.command(width=HAND_OPEN)

    def _return_to_observation(self) -> None:
        st = self.station
        self.executor.go_to(st.q_observation, st.X_WT_observation, HAND_OPEN)

    # ----------------------------------------------------------------- helpers for policies
    def feasible_mask(self, primitive: Primitive, params_map: np.ndarray,
                      observation: Observation | None = None) -> np.ndarray:
        """(60, 80) bool: which pixels' actions pass the batch check, given a per-pixel parameter map
        (dims, 60, 80) or (60*80, dims) of normalized parameters."""
        obs = observation or self.observation
        params = np.asarray(params_map)
        if params.ndim == 3:
            params = params.reshape(params.shape[0], -1).T
        return self.validator.batch_feasible(primitive, params, obs.heightmap).reshape(HEIGHTMAP_SHAPE)
