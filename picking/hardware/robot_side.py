"""The robot side of the LCM link, played in simulation by Drake's own systems: what drake-franka-driver and
franka_hand_driver do on the robot PC, on our simulated cell (simulation only; the hardware tests use it).

:class:`LcmRobotStation` is the simulated :class:`~picking.station.PickingStation` with its drivers replaced:
``PandaCommandReceiver`` reads ``lcmt_panda_command`` and either tracks the commanded joint positions with a
stiff joint PD (the driver's ``--control_mode=position`` joint loop) or applies the commanded torques plus
gravity compensation (``--control_mode=torque``: FCI adds gravity); ``SchunkWsgCommandReceiver`` reads the
hand command (mm, N). ``PandaStatusSender`` and ``SchunkWsgStatusSender`` answer with status after every
plant step, unless ``mute_status`` is set (a dead link, for the watchdog test).

:class:`RobotClock` is the clock a :class:`~picking.hardware.station.HardwareStation` is given instead of the
wall clock: sleeping advances this simulator, so host and robot run in lock step and a test is
deterministic and faster than real time.
"""

from __future__ import annotations

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status, lcmt_schunk_wsg_command, lcmt_schunk_wsg_status
from pydrake.all import (
    BasicVector,
    ConstantVectorSource,
    Context,
    DiagramBuilder,
    DiscreteDerivative,
    LeafSystem,
    MultibodyPlant,
    PdControllerGains,
)
from pydrake.lcm import DrakeLcmInterface
from pydrake.manipulation import (
    PandaCommandReceiver,
    PandaControlMode,
    PandaStatusSender,
    SchunkWsgCommandReceiver,
    SchunkWsgStatusSender,
)

from picking.cell import ARM_JOINTS
from picking.control import HandDriver, StateSplitter
from picking.hardware.lcm_systems import add_publisher, add_subscriber
from picking.robot import HAND_OPEN
from picking.scenario import Scenario
from picking.station import PickingStation

# Joint stiffness and damping of the position loop (drake-franka-driver's torque-for-position gains); the
# plant applies them implicitly, so they are stable at the scene's time step.
POSITION_KP = np.array([875.0, 1050.0, 1050.0, 875.0, 175.0, 350.0, 87.5])
POSITION_KD = np.array([37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5])


class GravityCompensation(LeafSystem):
    """Arm state in, the torques that hold the arm against gravity out (what FCI adds on the robot), from
    the 7-DoF control plant (arm + hand + camera masses)."""

    def __init__(self, control_plant: MultibodyPlant):
        super().__init__()
        self._plant, self._ctx = control_plant, control_plant.CreateDefaultContext()
        self.state_port = self.DeclareVectorInputPort("arm_state", 14)
        self.DeclareVectorOutputPort("torque", 7, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        self._plant.SetPositions(self._ctx, self.state_port.Eval(context)[:7])
        output.SetFromVector(-self._plant.CalcGravityGeneralizedForces(self._ctx))


class _Adder(LeafSystem):
    def __init__(self, n: int):
        super().__init__()
        a, b = self.DeclareVectorInputPort("a", n), self.DeclareVectorInputPort("b", n)
        self.DeclareVectorOutputPort("sum", n, lambda c, o: o.SetFromVector(a.Eval(c) + b.Eval(c)))


class _DesiredState(LeafSystem):
    """[q_cmd; v_cmd] for the plant's PD-controlled arm actuators."""

    def __init__(self):
        super().__init__()
        q, v = self.DeclareVectorInputPort("q", 7), self.DeclareVectorInputPort("v", 7)
        self.DeclareVectorOutputPort("x", 14, lambda c, o: o.SetFromVector(np.concatenate([q.Eval(c), v.Eval(c)])))


class _WsgState(LeafSystem):
    """Finger state (q1, q2, v1, v2) -> the WSG status's (distance between the fingers, its rate)."""

    def __init__(self):
        super().__init__()
        x = self.DeclareVectorInputPort("finger_state", 4)
        self.DeclareVectorOutputPort("state", 2, lambda c, o: o.SetFromVector(
            [x.Eval(c)[0] + x.Eval(c)[1], x.Eval(c)[2] + x.Eval(c)[3]]))


class LcmRobotStation(PickingStation):
    """The simulated cell driven over LCM by Drake's robot-side systems (module docstring)."""

    def __init__(self, scenario: Scenario, lcm: DrakeLcmInterface, control_mode: str | None = None):
        if scenario.hardware is None:
            raise ValueError(f"{scenario.source}: the robot side needs a scene with a hardware: section")
        self.lcm = lcm
        self.hw = scenario.hardware
        self.control_mode = control_mode or self.hw.control_mode
        self.mute_status = False
        super().__init__(scenario)
        self._publishers = [(p, p.GetMyContextFromRoot(self.context)) for p in self._status_publishers]

    def _configure_arm(self, plant: MultibodyPlant) -> None:
        if self.control_mode != "position":
            return
        for name, kp, kd in zip(ARM_JOINTS, POSITION_KP, POSITION_KD):
            plant.GetJointActuatorByName(name).set_controller_gains(PdControllerGains(p=kp, d=kd))

    def _add_drivers(self, builder: DiagramBuilder, time_step: float) -> tuple[dict, dict]:
        plant, lcm, ch = self.plant, self.lcm, self.hw.channels
        mode = PandaControlMode.kPosition if self.control_mode == "position" else PandaControlMode.kTorque
        arm_state = plant.get_state_output_port(self.models.arm)
        command_sub = add_subscriber(builder, lcm, ch.arm_command, lcmt_panda_command)
        receiver = builder.AddSystem(PandaCommandReceiver(7, mode))
        self.arm_receiver = receiver
        builder.Connect(command_sub.get_output_port(), receiver.get_message_input_port())
        split = builder.AddSystem(StateSplitter(7))
        builder.Connect(arm_state, split.GetInputPort("state"))
        builder.Connect(split.GetOutputPort("position"), receiver.get_position_measured_input_port())
        gravity = builder.AddSystem(GravityCompensation(self.control_plant))
        builder.Connect(arm_state, gravity.state_port)
        self.v_cmd = None
        position_cmd = split.GetOutputPort("position")  # torque mode: the driver reports what it measures
        if self.control_mode == "position":
            position_cmd = receiver.get_commanded_position_output_port()
            self.v_cmd = v_cmd = builder.AddSystem(DiscreteDerivative(7, time_step))
            builder.Connect(position_cmd, v_cmd.get_input_port())
            desired = builder.AddSystem(_DesiredState())
            builder.Connect(receiver.get_commanded_position_output_port(), desired.GetInputPort("q"))
            builder.Connect(v_cmd.get_output_port(), desired.GetInputPort("v"))
            builder.Connect(desired.GetOutputPort("x"), plant.get_desired_state_input_port(self.models.arm))
            builder.Connect(gravity.GetOutputPort("torque"), plant.get_actuation_input_port(self.models.arm))
        else:
            total = builder.AddSystem(_Adder(7))
            builder.Connect(receiver.get_commanded_torque_output_port(), total.GetInputPort("a"))
            builder.Connect(gravity.GetOutputPort("torque"), total.GetInputPort("b"))
            builder.Connect(total.GetOutputPort("sum"), plant.get_actuation_input_port(self.models.arm))
        status = builder.AddSystem(PandaStatusSender(7))
        builder.Connect(position_cmd, status.get_position_commanded_input_port())
        builder.Connect(split.GetOutputPort("position"), status.get_position_measured_input_port())
        builder.Connect(split.GetOutputPort("velocity"), status.get_velocity_measured_input_port())
        torque_cmd = (receiver.get_commanded_torque_output_port() if self.control_mode != "position"
                      else builder.AddSystem(ConstantVectorSource(np.zeros(7))).get_output_port())
        builder.Connect(torque_cmd, status.get_torque_commanded_input_port())
        builder.Connect(plant.get_net_actuation_output_port(self.models.arm), status.get_torque_measured_input_port())
        arm_pub = add_publisher(builder, lcm, ch.arm_status, lcmt_panda_status)
        builder.Connect(status.get_output_port(), arm_pub.get_input_port())

        hand_sub = add_subscriber(builder, lcm, ch.hand_command, lcmt_schunk_wsg_command)
        hand_receiver = builder.AddSystem(SchunkWsgCommandReceiver(HAND_OPEN, self.scenario.hand.grasp_force))
        builder.Connect(hand_sub.get_output_port(), hand_receiver.GetInputPort("command_message"))
        hand = builder.AddSystem(HandDriver())
        builder.Connect(hand_receiver.get_position_output_port(), hand.width_port)
        builder.Connect(plant.get_state_output_port(self.models.hand), hand.state_port)
        builder.Connect(hand.GetOutputPort("desired_state"), plant.get_desired_state_input_port(self.models.hand))
        wsg_state = builder.AddSystem(_WsgState())
        builder.Connect(plant.get_state_output_port(self.models.hand), wsg_state.GetInputPort("finger_state"))
        hand_status = builder.AddSystem(SchunkWsgStatusSender())
        builder.Connect(wsg_state.GetOutputPort("state"), hand_status.get_state_input_port())
        hand_pub = add_publisher(builder, lcm, ch.hand_status, lcmt_schunk_wsg_status)
        builder.Connect(hand_status.get_output_port(0), hand_pub.get_input_port())
        self._status_publishers = [arm_pub, hand_pub]
        return {}, {"arm.position_commanded": position_cmd,
                    "arm.torque_commanded": plant.get_net_actuation_output_port(self.models.arm),
                    "hand.width_measured": hand.GetOutputPort("width_measured")}

    def set_arm(self, q: np.ndarray, width: float | None = None) -> None:
        """Puts the arm at rest at ``q``; until a command arrives the receiver holds the measured position."""
        plant, ctx = self.plant, self.plant_context
        plant.SetPositions(ctx, self.models.arm, q)
        plant.SetVelocities(ctx, self.models.arm, np.zeros(7))
        if self.v_cmd is not None:  # position mode: hold q, and the commanded velocity filter sees q at rest
            self.arm_receiver.LatchInitialPosition(self.arm_receiver.GetMyMutableContextFromRoot(self.context))
            state = self.v_cmd.GetMyMutableContextFromRoot(self.context).get_mutable_discrete_state()
            state.get_mutable_vector(0).SetFromVector(q)
            state.get_mutable_vector(1).SetFromVector(q)
            state.get_mutable_vector(2).SetFromVector([2.0])
        if width is not None:
            plant.SetPositions(ctx, self.models.hand, [width / 2, width / 2])
            plant.SetVelocities(ctx, self.models.hand, [0.0, 0.0])

    def command(self, X_WT=None, width=None) -> None:
        raise RuntimeError("the robot side is commanded over LCM (picking.hardware.station.HardwareStation)")

    def publish_status(self) -> None:
        if not self.mute_status:
            for publisher, context in self._publishers:
                publisher.ForcedPublish(context)


class RobotClock:
    """A :class:`~picking.hardware.station.HardwareStation` clock driven by the simulated robot: ``now`` is
    its time, ``sleep_until`` delivers the pending LCM messages and steps it, publishing status every step."""

    def __init__(self, robot: LcmRobotStation):
        self.robot = robot
        self.fail_at: float | None = None  # raise KeyboardInterrupt when asked to sleep past this (a Ctrl-C)

    def now(self) -> float:
        return self.robot.time()

    def sleep_until(self, t: float) -> None:
        if self.fail_at is not None and t > self.fail_at:
            self.fail_at = None
            raise KeyboardInterrupt
        robot, dt = self.robot, self.robot.scenario.physics.time_step
        while robot.time() < t - 1e-9:
            robot.lcm.HandleSubscriptions(0)
            robot.simulator.AdvanceTo(min(t, robot.time() + dt))
            robot.publish_status()
