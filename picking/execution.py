"""Runs a validated primitive on the station, through its ports: Cartesian pose commands (tracked by
differential IK + impedance control) and hand width commands, advancing the simulator in control ticks.

Free-space travel between the observation pose and a primitive's pre-pose is collision-checked by the
validator; in ``teleport`` mode the simulator skips it (the arm is set at the pre-pose at rest), which
saves most of the simulated time per primitive. Everything near the objects is simulated.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from pydrake.all import RigidTransform

from picking.action_space import Primitive
from picking.objects import GRASP_SUCCESS_WIDTH
from picking.primitives import (
    CLOSE_TIME,
    CONTACT_ERROR,
    DESCEND_SPEED,
    LIFT_SPEED,
    PUSH_SPEED,
    Plan,
    interpolate,
)
from picking.robot import HAND_OPEN
from picking.station_interface import SimulatedStation, Station

TICK = 0.01  # s between pose commands (the diff-IK period)
TRAVEL_SPEED = 0.5  # m/s through free space when not teleporting


@dataclasses.dataclass
class Outcome:
    success: bool  # grasp: an object is held after the lift
    width: float  # finger opening after the lift (grasp), m
    contact: bool  # the descent stopped early on contact
    held: str | None  # name of the object in the hand (simulation's view)
    simulated_s: float


class Executor:
    """Drives one primitive at a time; ``observer(station)`` is called every tick (for recordings)."""

    def __init__(self, station: Station, teleport: bool = True,
                 observer: Callable[[Station], None] | None = None):
        if teleport and not isinstance(station, SimulatedStation):
            raise ValueError("teleport needs a simulated station (a real arm moves through free space)")
        self.station = station
        self.teleport = teleport
        self.observer = observer

    # ----------------------------------------------------------------- low level
    def _tick(self) -> None:
        self.station.advance(TICK)
        if self.observer is not None:
            self.observer(self.station)

    def move(self, X_from: RigidTransform, X_to: RigidTransform, speed: float,
             stop_on_contact: bool = False) -> bool:
        """Commands a straight Cartesian line; returns True when contact stopped it early."""
        distance = np.linalg.norm(X_to.translation() - X_from.translation())
        # Minimum-jerk timing (peak speed = 1.875 x mean): no velocity steps for the arm to lag behind.
        ticks = max(int(np.ceil(1.875 * distance / speed / TICK)), 1)
        direction = (X_to.translation() - X_from.translation()) / max(distance, 1e-9)
        p_prev, s_prev = self.station.tcp_pose().translation(), 0.0
        for k in range(1, ticks + 1):
            tau = k / ticks
            s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
            X_cmd = interpolate(X_from, X_to, s)
            self.station.command(X_WT=X_cmd)
            self._tick()
            if stop_on_contact:
                # Contact = the hand lags behind the reference and has stalled: it moved less than a third
                # of what was commanded this tick (a free arm lags too while accelerating, but keeps moving).
                p = self.station.tcp_pose().translation()
                lag = float(np.dot(X_cmd.translation() - p, direction))
                moved = float(np.dot(p - p_prev, direction))
                stalled = moved < 0.3 * (s - s_prev) * distance
                if lag > CONTACT_ERROR and (stalled or lag > 3 * CONTACT_ERROR):
                    # Stop where the hand is, as a force-triggered stop on the real arm would.
                    self.station.command(X_WT=self.station.tcp_pose())
                    return True
                p_prev, s_prev = p, s
        return False

    def hold(self, duration: float) -> None:
        for _ in range(max(int(round(duration / TICK)), 1)):
            self._tick()

    def go_to(self, q: np.ndarray, X: RigidTransform, width: float) -> None:
        """To a configuration through free space: set it (teleport) or move there."""
        if self.teleport:
            self.station.set_arm(q, width=width)
            return
        self.station.command(width=width)
        self.move(self.station.tcp_pose(), X, TRAVEL_SPEED)
        self.hold(0.2)

    # ----------------------------------------------------------------- primitives
    def grasp(self, plan: Plan, q_pre: np.ndarray) -> Outcome:
        st = self.station
        t0 = st.time()
        self.go_to(q_pre, plan.pre, plan.width)
        contact = self.move(plan.pre, plan.target, DESCEND_SPEED, stop_on_contact=True)
        st.command(width=0.0)
        self.hold(CLOSE_TIME)
        here = st.tcp_pose()
        self.move(here, RigidTransform(here.rotation(), plan.end.translation()), LIFT_SPEED)
        self.hold(0.1)
        width = float(st.output("hand.width_measured")[0])
        success = width > GRASP_SUCCESS_WIDTH
        held = self._held_object() if success else None
        return Outcome(success, width, contact, held, st.time() - t0)

    def shift(self, plan: Plan, q_pre: np.ndarray) -> Outcome:
        st = self.station
        t0 = st.time()
        self.go_to(q_pre, plan.pre, 0.0)
        # No stop on contact: pressing compliantly onto the object lets the push drag it by friction.
        self.move(plan.pre, plan.target, DESCEND_SPEED)
        contact = np.linalg.norm(plan.target.translation() - st.tcp_pose().translation()) > CONTACT_ERROR
        # The reference stays at the target depth, so the hand keeps pressing while it pushes.
        self.move(plan.target, plan.end, PUSH_SPEED)
        here = st.tcp_pose()
        self.move(here, RigidTransform(here.rotation(), plan.retreat.translation()), LIFT_SPEED)
        return Outcome(False, float(st.output("hand.width_measured")[0]), contact, None,
                       st.time() - t0)

    def place_in_second_bin(self) -> None:
        """Carries the held object over the place bin and opens the hand (a bin session)."""
        st = self.station
        above = RigidTransform(st.tcp_pose().rotation(), st.X_W_place_bin.translation() + [0.0, 0.0, 0.35])
        self.move(st.tcp_pose(), above, TRAVEL_SPEED)
        st.command(width=HAND_OPEN)
        self.hold(0.5)

    def _held_object(self) -> str | None:
        """The simulation's name of the object in the hand (None on a station that cannot tell)."""
        st = self.station
        if not isinstance(st, SimulatedStation):
            return None
        tcp = st.tcp_pose().translation()
        best, best_d = None, 0.08
        for obj in st.active_objects():
            d = np.linalg.norm(st.object_pose(obj).translation() - tcp)
            if d < best_d:
                best, best_d = obj.body_name, d
        return best

    def run(self, plan: Plan, q_pre: np.ndarray) -> Outcome:
        return self.grasp(plan, q_pre) if plan.primitive == Primitive.GRASP else self.shift(plan, q_pre)
