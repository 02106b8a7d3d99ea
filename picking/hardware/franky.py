"""The real cell through franky (``hardware.backend: franky``): libfranka's 1 kHz loop in C++, our
reference from Python.

franky-control bundles a libfranka recent enough for the FR3's current system images, which the LCM route
(drake-franka-driver, built with libfranka 0.8 / 0.10) is not (docs/hardware.md). The station keeps every
rule of :class:`~picking.hardware.real_station.RealStation`: the same diff-IK reference, speed-limited to
``hardware.max_speed`` and kept inside the robot model's joint limits, the workspace box checked before
anything is sent, the operator's consent before the first motion. franky tracks that reference with one
long-lived motion started at the first cycle:

* ``control_mode: position``: ``JointImpedanceTrackingMotion`` on the diff-IK joint positions and their
  velocity (``hardware.franky.joint_stiffness``);
* ``control_mode: impedance``: ``CartesianImpedanceTrackingMotion`` on the TCP pose of the diff-IK joints,
  expressed as franky's end effector (its ``F_T_EE`` from the robot, read at connection).

Safety, mapped onto franky's: libfranka's collision reflex (``set_collision_behavior`` with
``hardware.franky.collision_torque`` / ``collision_force``); a force reaction in franky's loop (any axis of
the estimated external force at the hand above ``contact_force``) that replaces the motion by a
``TorqueStopMotion``; and on our side every cycle the checks of :mod:`picking.hardware.safety` (a frozen
robot state, a joint torque over ``joint_torque_limits``, the TCP over 1.5 x ``max_speed``). Any of them,
a motion error franky reports, Ctrl-C or an exception in a cycle hold the arm: a ``TorqueStopMotion``
brings it to rest, after which libfranka leaves it standing (idle), and the station takes no more commands.

The hand: opening is ``Gripper.move_async``; closing is ``Gripper.grasp_async`` with the scene's grasp force
and tolerances wide enough that it holds whatever it closes on (the executor judges a grasp by the width,
as in simulation). Its width is read at most every ``GRIPPER_READ_PERIOD`` (each read is a network round).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from pydrake.all import AngleAxis, RigidTransform

from picking.cell import TCP_FRAME
from picking.hardware.real_station import RealStation
from picking.hardware.safety import SafetyStop, ask_operator, check_status
from picking.robot import HAND_OPEN
from picking.scenario import Scenario

FLANGE_FRAME = "panda_link8"  # libfranka's F frame
BASE_FRAME = "panda_link0"  # libfranka's O frame
GRIPPER_READ_PERIOD = 0.05  # s between two reads of the finger width
GRASP_TOLERANCE = 1.0  # m, epsilon inner and outer of a grasp: it holds at any width


class RobotClock:
    """The robot's own clock (libfranka's state time) as the station's: on the arm it runs with the wall
    clock; a simulator behind the same protocol (franky-sim) may run slower, and the reference then keeps
    its speeds in the robot's time. Waiting on it is the watchdog: a robot time that stops advancing for
    ``timeout`` s of wall time raises :class:`SafetyStop`."""

    def __init__(self, robot, timeout: float):
        self.robot, self.timeout = robot, timeout

    def now(self) -> float:
        return float(self.robot.state.time.to_sec())

    def sleep_until(self, t: float) -> None:
        last, since = self.now(), time.monotonic()
        while last < t:
            time.sleep(0.0005)
            now = self.now()
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since > self.timeout:
                raise SafetyStop(f"the arm's state stopped for {self.timeout} s (hardware.status_timeout)")


def import_franky():
    """The franky module, or one line saying how to install it."""
    try:
        import franky
    except ImportError as e:
        raise RuntimeError(f"hardware.backend franky needs franky-control: pip install -e '.[hardware]' ({e})") from None
    return franky


class FrankyStation(RealStation):
    """The real cell through franky (module docstring). ``franky`` (the module) is injectable: the tests
    pass a fake one, or the real one connected to franky-sim."""

    backend = "franky"
    _width_read_at = -np.inf  # when the finger width was last read (clock time)

    def __init__(self, scenario: Scenario, clock=None, confirm: Callable[[str], bool] = ask_operator, camera=None,
                 franky=None):
        super().__init__(scenario, clock=clock, confirm=confirm, camera=camera)
        self._robot_clock = clock is None  # paced by the robot's clock once connected (RobotClock)
        self.franky = franky if franky is not None else import_franky()
        self.cfg = self.hw.franky
        self.sent = {"arm": 0, "hand": 0}  # references and gripper commands sent
        self.events: list[str] = []  # what franky reported (reactions, errors), newest last
        self._connect()

    # ----------------------------------------------------------------- connection
    def _connect(self) -> None:
        fr, cfg = self.franky, self.cfg
        realtime = fr.RealtimeConfig.Enforce if cfg.realtime else fr.RealtimeConfig.Ignore
        try:
            self.robot = fr.Robot(cfg.hostname, realtime_config=realtime)
            self.gripper = fr.Gripper(cfg.hostname)
        except Exception as e:  # franky's NetworkException, IncompatibleVersionException, a missing RT kernel
            raise SafetyStop(f"cannot reach the arm at {cfg.hostname} (hardware.franky.hostname): "
                             f"{type(e).__name__}: {e}") from None
        if self._robot_clock:
            self.clock = RobotClock(self.robot, self.hw.status_timeout)
        if self.robot.has_errors:
            raise SafetyStop(f"the arm at {cfg.hostname} reports errors ({self.robot.state.current_errors}); clear "
                             "them (Desk, or franky's recover_from_errors) before a session")
        self.robot.relative_dynamics_factor = cfg.dynamics_factor
        self.robot.set_collision_behavior([cfg.collision_torque] * 7, [cfg.collision_force] * 6)
        self._refresh()
        q = self.arm_positions()
        # Our TCP as franky's end effector: TCP -> flange (our model) -> EE (the robot's F_T_EE).
        X_F_EE = RigidTransform(np.asarray(self._state.F_T_EE.matrix))
        X_F_TCP = self._forward(q, FLANGE_FRAME).inverse().multiply(self._forward(q, TCP_FRAME))
        self._X_TCP_EE = X_F_TCP.inverse().multiply(X_F_EE)
        self._X_OW = self._forward(q, BASE_FRAME).inverse()
        self._reset_reference(q)
        self._q_sent = q.copy()
        self._motion = None
        self._contact: str | None = None
        self._state_time, self._state_seen = float(self._state.time.to_sec()), self.clock.now()
        self._width = self._read_width(force=True)
        self._width_sent = self._width  # the hand is where it is: nothing to send yet

    def _start_motion(self) -> None:
        """One tracking motion for the whole session, from the measured state, with the force reaction."""
        fr, cfg = self.franky, self.cfg
        low, high = self.control_plant.GetPositionLowerLimits(), self.control_plant.GetPositionUpperLimits()
        if self.hw.control_mode == "position":
            motion = fr.JointImpedanceTrackingMotion(stiffness=np.asarray(cfg.joint_stiffness),
                                                     damping=np.asarray(cfg.joint_damping),
                                                     max_delta_tau=cfg.max_torque_step,
                                                     lower_joint_limits=low, upper_joint_limits=high)
        else:
            motion = fr.CartesianImpedanceTrackingMotion(translational_stiffness=cfg.translational_stiffness,
                                                         rotational_stiffness=cfg.rotational_stiffness,
                                                         max_delta_tau=cfg.max_torque_step,
                                                         lower_joint_limits=low, upper_joint_limits=high)
        f = cfg.contact_force
        force = [fr.Measure.FORCE_X, fr.Measure.FORCE_Y, fr.Measure.FORCE_Z]
        over = (force[0] > f) | (force[0] < -f) | (force[1] > f) | (force[1] < -f) | (force[2] > f) | (force[2] < -f)
        reaction = fr.TorqueReaction(over, fr.TorqueStopMotion())
        reaction.register_callback(self._on_contact)
        motion.add_reaction(reaction)
        self._motion, self._X_OE_sent, self._V_sent = motion, None, np.zeros(6)
        self._send_arm(self.arm_positions(), np.zeros(7))  # the first reference: stay where it is
        self.robot.move(motion, asynchronous=True)

    def _on_contact(self, state, _rel=None, _abs=None) -> None:
        # Called in franky's control thread: note it; the next cycle holds the arm.
        force = np.round(np.asarray(state.O_F_ext_hat_K)[:3], 1).tolist()
        self._contact = (f"external force {force} N at the hand over hardware.franky.contact_force "
                         f"{self.cfg.contact_force} N")

    # ----------------------------------------------------------------- the station ports
    def output(self, name: str):
        s = self._state
        ports = {
            "arm.position_measured": lambda: s.q,
            "arm.velocity_measured": lambda: s.dq,
            "arm.torque_measured": lambda: s.tau_J,
            "arm.torque_commanded": lambda: s.tau_J_d,
            "arm.position_commanded": lambda: self._q_sent,
            "arm.external_force": lambda: s.O_F_ext_hat_K,
            "hand.width_measured": lambda: [self._read_width()],
        }
        if name in ports:
            return np.array(ports[name](), dtype=float)
        return self._camera_output(name, ports)

    def _refresh(self) -> None:
        self._state = self.robot.state

    def _read_width(self, force: bool = False) -> float:
        now = self.clock.now()
        if force or now - self._width_read_at >= GRIPPER_READ_PERIOD:
            self._width_measured, self._width_read_at = float(self.gripper.width), now
        return self._width_measured

    # ----------------------------------------------------------------- one command cycle
    def _cycle(self) -> None:
        self._refresh()
        if self._motion is None:
            self._start_motion()
        q, v = self.arm_positions(), self.output("arm.velocity_measured")
        problem = self._problem(q, v)
        if problem is not None:
            self.hold(problem)
            raise SafetyStop(f"arm held: {problem}")
        q_ref, _ = self._step_reference(q, v)
        self._send_arm(q_ref, (q_ref - self._q_sent) / self.hw.control_period)
        if abs(self._width - self._width_sent) > 1e-6:
            self._send_hand(self._width)

    def _problem(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """Why the arm must be held now: franky stopped the motion (a reaction, an error), or our checks."""
        if self._contact is not None:
            return self._contact
        if not self.robot.is_in_control:
            try:
                self.robot.poll_motion()  # raises what ended the motion
            except Exception as e:
                return f"franky: {type(e).__name__}: {e}"
            return "franky's tracking motion ended"
        now, t = self.clock.now(), float(self._state.time.to_sec())
        if t != self._state_time:
            self._state_time, self._state_seen = t, now
        return check_status(now - self._state_seen, self.output("arm.torque_measured"), self._tcp_speed(q, v), self.hw)

    def _send_arm(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        fr = self.franky
        if self.hw.control_mode == "position":
            self._motion.set_reference(fr.JointReference(q=q_ref, dq=v_ref))
        else:
            # the pose and its twist (so that franky's damping acts on the velocity error, as ours does)
            X_OE = self._X_OW.multiply(self._forward(q_ref, TCP_FRAME)).multiply(self._X_TCP_EE)
            X_prev = self._X_OE_sent if self._X_OE_sent is not None else X_OE
            dt = self.hw.control_period
            turn = AngleAxis((X_OE.rotation().multiply(X_prev.rotation().inverse())).matrix())
            velocity = np.concatenate([(X_OE.translation() - X_prev.translation()) / dt, turn.axis() * turn.angle() / dt])
            acceleration = (velocity - self._V_sent) / dt
            self._motion.set_reference(fr.CartesianReference(
                fr.Affine(X_OE.GetAsMatrix4()), fr.Twist(velocity[:3], velocity[3:]),
                fr.TwistAcceleration(acceleration[:3], acceleration[3:])))
            self._X_OE_sent, self._V_sent = X_OE, velocity
        self._q_sent = np.array(q_ref)
        self.sent["arm"] += 1

    def _send_hand(self, width: float) -> None:
        speed, measured = self.cfg.gripper_speed, self._read_width(force=True)
        if width < measured:
            self.gripper.grasp_async(width, speed, self.scenario.hand.grasp_force, GRASP_TOLERANCE, GRASP_TOLERANCE)
        else:
            self.gripper.move_async(min(width, HAND_OPEN), speed)
        self._width_sent = width
        self.sent["hand"] += 1

    def hold(self, reason: str) -> None:
        """Brings the arm to rest (franky's TorqueStopMotion; libfranka then keeps it standing) and takes no
        more commands. Whatever franky says on the way is kept in ``events``; the hold itself never raises."""
        self.held = reason
        self.events.append(reason)
        try:
            if self.robot.is_in_control:
                self.robot.move(self.franky.TorqueStopMotion(), asynchronous=True)
                self.robot.join_motion()
        except Exception as e:  # the motion ended in an error already (a reflex): the robot stopped itself
            self.events.append(f"franky during the hold: {type(e).__name__}: {e}")

    def close(self) -> None:
        """Holds the arm at the end of a session, if it was ever moved (a dry run starts no motion)."""
        if self.held is None and self._motion is not None:
            self.hold("session closed")
