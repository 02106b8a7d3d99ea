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
from pydrake.all import (
    DiagramBuilder,
    DiscreteDerivative,
    JacobianWrtVariable,
    RigidTransform,
    Simulator,
)
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.manipulation import (
    PandaCommandSender,
    PandaControlMode,
    PandaStatusReceiver,
    SchunkWsgCommandSender,
    SchunkWsgStatusReceiver,
)

from picking.cell import CAMERA_FRAME, TCP_FRAME, cell_frames
from picking.control import CartesianImpedanceController, ImpedanceGains, make_diff_ik
from picking.hardware.lcm_systems import add_publisher, add_subscriber
from picking.hardware.safety import (
    OperatorAbort,
    SafetyStop,
    WallClock,
    ask_operator,
    check_status,
    check_workspace,
)
from picking.robot import HAND_OPEN, READY_Q, make_control_plant, observation_camera_pose, solve_arm_ik
from picking.scenario import Scenario


class HardwareStation:
    """The real cell behind the station ports (module docstring). ``lcm``, ``clock`` (``now``,
    ``sleep_until``), ``confirm`` (question -> bool) and ``camera`` are injectable for tests."""

    def __init__(self, scenario: Scenario, lcm: DrakeLcmInterface | None = None, clock=None,
                 confirm: Callable[[str], bool] = ask_operator, camera=None):
        if scenario.hardware is None:
            raise ValueError(f"{scenario.source}: no hardware: section; this scene is simulated")
        self.scenario, self.hw = scenario, scenario.hardware
        self.lcm = lcm if lcm is not None else DrakeLcm(self.hw.lcm_url)
        self.clock = clock if clock is not None else WallClock()
        self.confirm, self.camera = confirm, camera
        self.X_W_source_bin, self.X_W_place_bin = cell_frames(scenario)
        self.control_plant = make_control_plant(scenario)
        self._fk = self.control_plant.CreateDefaultContext()
        self._tcp = self.control_plant.GetFrameByName(TCP_FRAME)
        self.X_WC_observation = observation_camera_pose(self.X_W_source_bin, scenario.camera.observation_height)
        self.q_observation = solve_arm_ik(self.control_plant, CAMERA_FRAME, self.X_WC_observation, READY_Q,
                                          limit_margin=0.1)
        if self.q_observation is None:
            raise RuntimeError(f"no IK solution for the observation pose; check camera in {scenario.source}")
        self.X_WT_observation = self._forward(self.q_observation, TCP_FRAME)
        self._build_link()
        self._build_control()
        self.sent = {"arm": 0, "hand": 0}  # messages published, by device
        self.held: str | None = None  # why the arm was held, once it was
        self._confirmed = not self.hw.confirm_first_motion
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

    def _build_control(self) -> None:
        """Diff IK -> (v_ref) -> impedance, stepped once per command cycle on its own clock (k x period)."""
        period, plant = self.hw.control_period, self.control_plant
        builder = DiagramBuilder()
        diff_ik = builder.AddSystem(make_diff_ik(plant, TCP_FRAME, period, self.q_observation, self.hw.max_speed))
        impedance = builder.AddSystem(CartesianImpedanceController(
            plant, TCP_FRAME, ImpedanceGains(), np.asarray(self.hw.joint_torque_limits)))
        v_ref = builder.AddSystem(DiscreteDerivative(7, period))
        builder.Connect(diff_ik.GetOutputPort("joint_positions"), impedance.q_ref_port)
        builder.Connect(diff_ik.GetOutputPort("joint_positions"), v_ref.get_input_port())
        builder.Connect(v_ref.get_output_port(), impedance.v_ref_port)
        builder.ExportInput(diff_ik.GetInputPort("X_AE_desired"), "X_WT")
        builder.ExportInput(impedance.state_port, "arm_state")
        builder.ExportOutput(diff_ik.GetOutputPort("joint_positions"), "q_ref")
        builder.ExportOutput(impedance.GetOutputPort("torque"), "torque")
        self._control = builder.Build()
        self._control_sim = Simulator(self._control)
        self._control_ctx = self._control_sim.get_mutable_context()
        self._diff_ik, self._v_ref = diff_ik, v_ref

    def _connect(self) -> None:
        """Waits for the first arm and hand status, then makes the reference the measured posture."""
        start = self.clock.now()
        while True:
            self._drain()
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
        self._next: float | None = None

    def _reset_reference(self, q: np.ndarray) -> None:
        """Diff IK, the reference velocity and the commanded pose all at ``q``, at rest."""
        self._diff_ik.SetPositions(self._diff_ik.GetMyMutableContextFromRoot(self._control_ctx), q)
        state = self._v_ref.GetMyMutableContextFromRoot(self._control_ctx).get_mutable_discrete_state()
        state.get_mutable_vector(0).SetFromVector(q)
        state.get_mutable_vector(1).SetFromVector(q)
        state.get_mutable_vector(2).SetFromVector([2.0])
        self._X_cmd = self._forward(q, TCP_FRAME)
        self._q_sent, self._tau_sent = q.copy(), np.zeros(7)

    # ----------------------------------------------------------------- the station ports
    def command(self, X_WT: RigidTransform | None = None, width: float | None = None) -> None:
        if self.held is not None:
            raise SafetyStop(f"the arm is held ({self.held}); no more commands")
        if X_WT is not None:
            check_workspace(X_WT.translation(), self.hw)  # before anything is sent
            self._X_cmd = X_WT
        if width is not None:
            self._width = float(np.clip(width, 0.0, HAND_OPEN))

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
        if name.startswith("camera.") and self.camera is not None:
            frame = self.capture()
            return {"camera.rgb_image": frame["rgb"], "camera.depth_image": frame["depth"],
                    "camera.pose": frame["X_WC"]}[name]
        raise KeyError(f"no port {name!r} on the hardware station; ports: {', '.join(ports)}, camera.*")

    def time(self) -> float:
        return float(self.clock.now())

    def arm_positions(self) -> np.ndarray:
        return self.output("arm.position_measured")

    def tcp_pose(self) -> RigidTransform:
        return self._forward(self.arm_positions(), TCP_FRAME)

    def tcp_commanded(self) -> RigidTransform | None:
        return self._X_cmd

    def capture(self) -> dict:
        if self.camera is None:
            raise RuntimeError("no camera on this hardware station")
        self._drain()  # the camera pose from the newest joint positions
        frame = self.camera.capture()
        return {**frame, "X_WC": self._forward(self.arm_positions(), CAMERA_FRAME)}

    def intrinsics(self):
        if self.camera is None:
            raise RuntimeError("no camera on this hardware station")
        return self.camera.intrinsics

    def advance(self, duration: float) -> None:
        """Runs command cycles for ``duration`` s of the clock; any exception on the way holds the arm."""
        if self.held is not None:
            raise SafetyStop(f"the arm is held ({self.held})")
        if not self._confirmed:
            if not self.confirm(f"{self.scenario.source}: the arm will move ({self.hw.control_mode} mode, TCP speed "
                                f"<= {self.hw.max_speed} m/s). Is the cell clear?"):
                raise OperatorAbort("the operator did not confirm the first motion; nothing was sent")
            self._confirmed = True
        period = self.hw.control_period
        try:
            now = self.clock.now()
            end = now + duration
            if self._next is None or self._next < now - period:
                self._next = now  # the first cycle, or we fell behind: restart the schedule now
            while self._next < end - 1e-9:
                self.clock.sleep_until(self._next)
                self._cycle()
                self._next += period
            self.clock.sleep_until(end)
        except BaseException as e:
            if self.held is None:
                self.hold(f"{type(e).__name__} during a command cycle")
            raise

    # ----------------------------------------------------------------- one command cycle
    def _on_status(self, _data: bytes) -> None:
        self._status_time = self.clock.now()
        self._status_count += 1

    def _on_hand_status(self, _data: bytes) -> None:
        self._hand_count += 1

    def _drain(self) -> None:
        while self.lcm.HandleSubscriptions(0) > 0:
            pass
        self._link.ExecuteForcedEvents(self._link_ctx, publish=False)  # received messages -> receivers

    def _cycle(self) -> None:
        self._drain()
        q = self.arm_positions()
        v = self.output("arm.velocity_measured")
        problem = check_status(self.clock.now() - self._status_time, self.output("arm.torque_measured"),
                               self._tcp_speed(q, v), self.hw)
        if problem is not None:
            self.hold(problem)
            raise SafetyStop(f"arm held: {problem}")
        ctx = self._control_ctx
        self._control.GetInputPort("X_WT").FixValue(ctx, self._X_cmd)
        self._control.GetInputPort("arm_state").FixValue(ctx, np.concatenate([q, v]))
        self._control_sim.AdvanceTo(ctx.get_time() + self.hw.control_period)
        q_ref = self._control.GetOutputPort("q_ref").Eval(ctx)
        tau = self._control.GetOutputPort("torque").Eval(ctx)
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

    def __enter__(self) -> HardwareStation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------------- kinematics
    def _forward(self, q: np.ndarray, frame: str) -> RigidTransform:
        self.control_plant.SetPositions(self._fk, q)
        return self.control_plant.GetFrameByName(frame).CalcPoseInWorld(self._fk)

    def _tcp_speed(self, q: np.ndarray, v: np.ndarray) -> float:
        plant = self.control_plant
        plant.SetPositions(self._fk, q)
        J = plant.CalcJacobianTranslationalVelocity(self._fk, JacobianWrtVariable.kV, self._tcp, np.zeros(3),
                                                    plant.world_frame(), plant.world_frame())
        return float(np.linalg.norm(J @ v))


def make_hardware_station(scenario: Scenario, record_camera: str | None = None, **kwargs) -> HardwareStation:
    """The hardware counterpart of :func:`picking.station.make_station` (the camera from the scene; with
    ``record_camera`` every frame it captures is kept in that file, for ``hardware.camera.replay``)."""
    if "camera" not in kwargs:
        from picking.hardware.realsense import RealSenseCamera

        kwargs["camera"] = RealSenseCamera(scenario, record_to=record_camera)
    return HardwareStation(scenario, **kwargs)
