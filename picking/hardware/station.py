"""The hardware station: the :class:`~picking.station_interface.Station` ports on the real cell.

Arm: RobotLocomotion's drake-franka-driver over LCM, through Drake's ``PandaCommandSender`` and
``PandaStatusReceiver``. The commanded TCP pose goes through the same differential IK as in simulation
(:func:`picking.control.make_diff_ik`, the TCP speed limited to ``hardware.max_speed``); each command cycle
sends one message in one control mode: the diff-IK joint positions (``position``; the driver's 1 kHz joint
loop tracks them) or our Cartesian impedance torques with gravity removed (``impedance``; FCI adds
gravity), clipped to ``hardware.joint_torque_limits``. Messages are stamped with wall-clock ``utime``: the
driver drops commands older than its ``--expire_sec`` by its own wall clock, while Drake's sender stamps
its context's time, so the sender's context is set to wall-clock time before each publish.

Hand: franka_hand_driver speaks the WSG messages (mm, N): Drake's ``SchunkWsgCommandSender`` /
``SchunkWsgStatusReceiver``; the width command is the finger opening, the force the scene's grasp force.

Every cycle drains the LCM queue first, so the newest status is used and none piles up. The measured TCP
pose is forward kinematics of the measured joints through our robot model (:mod:`picking.robot`).

Safety (:mod:`picking.hardware.safety`): a commanded pose outside the workspace box is refused before any
message is sent; stale status, an over-limit joint torque or TCP speed send a hold (the last measured joint
positions; in impedance mode the impedance torques towards them) and raise :class:`SafetyStop`; Ctrl-C and
any other exception in a cycle send the hold too and propagate; the first motion waits for the operator.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status, lcmt_schunk_wsg_command, lcmt_schunk_wsg_status
from pydrake.all import DiagramBuilder
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.manipulation import (
    PandaCommandSender,
    PandaControlMode,
    PandaStatusReceiver,
    SchunkWsgCommandSender,
    SchunkWsgStatusReceiver,
)

from picking.hardware.lcm_systems import add_publisher, add_subscriber
from picking.hardware.real_station import RealStation
from picking.hardware.safety import SafetyStop, ask_operator, check_status
from picking.scenario import Scenario


class HardwareStation(RealStation):
    """The real cell over Drake LCM (module docstring); ``lcm`` is injectable for tests (``memq://``)."""

    backend = "drake-franka-driver over LCM"

    def __init__(self, scenario: Scenario, lcm: DrakeLcmInterface | None = None, clock=None,
                 confirm: Callable[[str], bool] = ask_operator, camera=None):
        super().__init__(scenario, clock=clock, confirm=confirm, camera=camera)
        self.lcm = lcm if lcm is not None else DrakeLcm(self.hw.lcm_url)
        self._build_link()
        self.sent = {"arm": 0, "hand": 0}  # messages published, by device
        self._status_time = None
        self._status_count = self._hand_count = 0
        self.lcm.Subscribe(self.hw.channels.arm_status, self._on_status)
        self.lcm.Subscribe(self.hw.channels.hand_status, self._on_hand_status)
        self._connect()

    # ----------------------------------------------------------------- construction
    def _build_link(self) -> None:
        """The LCM end: Drake's senders and receivers, evaluated (never simulated) in one context."""
        ch, lcm = self.hw.channels, self.lcm
        builder = DiagramBuilder()
        mode = PandaControlMode.kPosition if self.hw.control_mode == "position" else PandaControlMode.kTorque
        sender = builder.AddSystem(PandaCommandSender(7, mode))
        arm_pub = add_publisher(builder, lcm, ch.arm_command, lcmt_panda_command)
        builder.Connect(sender.get_output_port(), arm_pub.get_input_port())
        hand_sender = builder.AddSystem(SchunkWsgCommandSender(self.scenario.hand.grasp_force))
        hand_pub = add_publisher(builder, lcm, ch.hand_command, lcmt_schunk_wsg_command)
        builder.Connect(hand_sender.get_command_output_port(), hand_pub.get_input_port())
        arm_sub = add_subscriber(builder, lcm, ch.arm_status, lcmt_panda_status)
        status = builder.AddSystem(PandaStatusReceiver(7))
        builder.Connect(arm_sub.get_output_port(), status.get_input_port())
        hand_sub = add_subscriber(builder, lcm, ch.hand_status, lcmt_schunk_wsg_status)
        hand_status = builder.AddSystem(SchunkWsgStatusReceiver())
        builder.Connect(hand_sub.get_output_port(), hand_status.get_status_input_port())
        self._link = builder.Build()
        self._link_ctx = ctx = self._link.CreateDefaultContext()
        self._sender, self._hand_sender, self._status, self._hand_status = sender, hand_sender, status, hand_status
        self._arm_pub = (arm_pub, arm_pub.GetMyContextFromRoot(ctx))
        self._hand_pub = (hand_pub, hand_pub.GetMyContextFromRoot(ctx))
        self._sender_ctx = sender.GetMyMutableContextFromRoot(ctx)
        self._hand_sender_ctx = hand_sender.GetMyMutableContextFromRoot(ctx)
        self._status_ctx = status.GetMyContextFromRoot(ctx)
        self._hand_status_ctx = hand_status.GetMyContextFromRoot(ctx)

    def _connect(self) -> None:
        """Waits for the first arm and hand status, then makes the reference the measured posture."""
        start = self.clock.now()
        while True:
            self._refresh()
            if self._status_count and self._hand_count:
                break
            if self.clock.now() - start > self.hw.connect_timeout:
                raise SafetyStop(f"no status on {self.hw.channels.arm_status} and {self.hw.channels.hand_status} "
                                 f"within {self.hw.connect_timeout} s (hardware.connect_timeout): are the drivers up, "
                                 f"on {self.hw.lcm_url}?")
            self.clock.sleep_until(self.clock.now() + self.hw.control_period)
        self._reset_reference(self.arm_positions())
        self._width = float(self.output("hand.width_measured")[0])
        self._width_sent: float | None = self._width  # the hand is where it is: nothing to send yet

    def _reset_reference(self, q: np.ndarray) -> None:
        super()._reset_reference(q)
        self._q_sent, self._tau_sent = q.copy(), np.zeros(7)

    # ----------------------------------------------------------------- the station ports
    def output(self, name: str):
        ports = {
            "arm.position_measured": lambda: self._status.get_position_measured_output_port().Eval(self._status_ctx),
            "arm.velocity_measured": lambda: self._status.get_velocity_measured_output_port().Eval(self._status_ctx),
            "arm.torque_measured": lambda: self._status.get_torque_measured_output_port().Eval(self._status_ctx),
            "arm.position_commanded": lambda: self._q_sent.copy(),
            "arm.torque_commanded": lambda: self._tau_sent.copy(),
            "hand.width_measured": lambda: np.array(
                [self._hand_status.get_state_output_port().Eval(self._hand_status_ctx)[0]]),
        }
        if name in ports:
            return np.asarray(ports[name](), dtype=float)
        return self._camera_output(name, ports)

    # ----------------------------------------------------------------- one command cycle
    def _on_status(self, _data: bytes) -> None:
        self._status_time = self.clock.now()
        self._status_count += 1

    def _on_hand_status(self, _data: bytes) -> None:
        self._hand_count += 1

    def _refresh(self) -> None:
        while self.lcm.HandleSubscriptions(0) > 0:
            pass
        self._link.ExecuteForcedEvents(self._link_ctx, publish=False)  # received messages -> receivers

    def _cycle(self) -> None:
        self._refresh()
        q = self.arm_positions()
        v = self.output("arm.velocity_measured")
        problem = check_status(self.clock.now() - self._status_time, self.output("arm.torque_measured"),
                               self._tcp_speed(q, v), self.hw)
        if problem is not None:
            self.hold(problem)
            raise SafetyStop(f"arm held: {problem}")
        q_ref, tau = self._step_reference(q, v)
        self._send_arm(q_ref, self._without_gravity(q, tau))
        if self._width_sent is None or abs(self._width - self._width_sent) > 1e-6:
            self._send_hand(self._width)

    def _without_gravity(self, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Our controller compensates gravity; FCI does it on the robot, so take ours out (and re-clip)."""
        self.control_plant.SetPositions(self._fk, q)
        tau = tau + self.control_plant.CalcGravityGeneralizedForces(self._fk)
        limits = np.asarray(self.hw.joint_torque_limits)
        return np.clip(tau, -limits, limits)

    def _send_arm(self, q: np.ndarray, tau: np.ndarray) -> None:
        if self.hw.control_mode == "position":
            self._sender.get_position_input_port().FixValue(self._sender_ctx, q)
        else:
            self._sender.get_torque_input_port().FixValue(self._sender_ctx, tau)
        self._publish(self._arm_pub)
        self._q_sent, self._tau_sent = np.array(q), np.array(tau)
        self.sent["arm"] += 1

    def _send_hand(self, width: float) -> None:
        self._hand_sender.get_position_input_port().FixValue(self._hand_sender_ctx, [width])
        self._hand_sender.get_force_limit_input_port().FixValue(self._hand_sender_ctx, [self.scenario.hand.grasp_force])
        self._publish(self._hand_pub)
        self._width_sent = width
        self.sent["hand"] += 1

    def _publish(self, publisher) -> None:
        # Drake's senders stamp utime from their context's clock: make that clock the wall clock.
        self._link_ctx.SetTime(time.time())
        publisher[0].ForcedPublish(publisher[1])

    def hold(self, reason: str) -> None:
        """Sends one hold command (stay at the last measured joint positions) and takes no more commands."""
        self.held = reason
        q = self.arm_positions()
        self._reset_reference(q)
        tau = np.zeros(7)
        if self.hw.control_mode == "impedance":
            ctx = self._control_ctx
            self._control.GetInputPort("X_WT").FixValue(ctx, self._X_cmd)
            self._control.GetInputPort("arm_state").FixValue(ctx, np.concatenate([q, np.zeros(7)]))
            tau = self._without_gravity(q, self._control.GetOutputPort("torque").Eval(ctx))
        self._send_arm(q, tau)

    def close(self) -> None:
        """Holds the arm at the end of a session, if it was ever commanded (the driver holds its own
        start posture until the first command; a dry run sends nothing at all)."""
        if self.held is None and self.sent["arm"]:
            self.hold("session closed")



def make_hardware_station(scenario: Scenario, record_camera: str | None = None, **kwargs) -> RealStation:
    """The hardware counterpart of :func:`picking.station.make_station`: the arm through the scene's
    ``hardware.backend`` (LCM or franky), the camera from the scene (with ``record_camera`` every frame it
    captures is kept in that file, for ``hardware.camera.replay``)."""
    if "camera" not in kwargs:
        from picking.hardware.realsense import RealSenseCamera

        kwargs["camera"] = RealSenseCamera(scenario, record_to=record_camera)
    if scenario.hardware is not None and scenario.hardware.backend == "franky":
        from picking.hardware.franky import FrankyStation

        return FrankyStation(scenario, **kwargs)
    return HardwareStation(scenario, **kwargs)
