"""The arm and hand drivers: a Cartesian impedance controller behind differential IK, and a width-and-force
hand driver, as on the real Franka.

Arm: the commanded TCP pose goes through Drake's ``DifferentialInverseKinematicsIntegrator``, which keeps
the reference inside the joint position and velocity limits and yields a joint posture ``q_ref``. The
impedance law then pulls the real TCP towards ``X_ref = FK(q_ref)``:

    tau = J^T (K e + D J (v_ref - v)) + N^T (K_null (q_ref - q) - D_null v) + tau_gravity + C(q, v) v

with ``v_ref`` the reference joint velocity (a discrete derivative of ``q_ref``), ``e`` the pose error
(rotation as an angle-axis vector, then translation, both in world) and ``N``
the dynamically consistent null-space projector. Contact makes the arm yield like the real arm does.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.all import (
    BasicVector,
    Context,
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
    JacobianWrtVariable,
    LeafSystem,
    MultibodyPlant,
)


@dataclasses.dataclass
class ImpedanceGains:
    """Stiffness and damping of the Cartesian impedance law (damping is near critical for the arm's
    reflected inertia)."""

    translational_stiffness: float = 1500.0  # N/m
    rotational_stiffness: float = 80.0  # N m/rad
    translational_damping: float = 90.0  # N s/m
    rotational_damping: float = 8.0  # N m s/rad
    null_stiffness: float = 10.0  # N m/rad, pulls joints towards the diff-IK posture
    null_damping: float = 2.0  # N m s/rad


class CartesianImpedanceController(LeafSystem):
    """Inputs ``q_ref`` (7), ``v_ref`` (7) and ``arm_state`` (q, v: 14); output ``torque`` (7), clipped to
    the torque limits. Damping acts on the velocity error, so tracking a moving reference has no lag."""

    def __init__(self, control_plant: MultibodyPlant, tcp_frame_name: str, gains: ImpedanceGains,
                 torque_limits: np.ndarray):
        super().__init__()
        self._plant = control_plant
        self._context = control_plant.CreateDefaultContext()
        self._ref_context = control_plant.CreateDefaultContext()
        self._tcp = control_plant.GetFrameByName(tcp_frame_name)
        self._world = control_plant.world_frame()
        self._limits = np.asarray(torque_limits, dtype=float)
        n = control_plant.num_positions()
        self._k = np.diag([gains.rotational_stiffness] * 3 + [gains.translational_stiffness] * 3)
        self._d = np.diag([gains.rotational_damping] * 3 + [gains.translational_damping] * 3)
        self._k_null, self._d_null = gains.null_stiffness, gains.null_damping
        self.q_ref_port = self.DeclareVectorInputPort("q_ref", n)
        self.v_ref_port = self.DeclareVectorInputPort("v_ref", n)
        self.state_port = self.DeclareVectorInputPort("arm_state", 2 * n)
        self.DeclareVectorOutputPort("torque", n, self._calc_torque)

    def _calc_torque(self, context: Context, output: BasicVector) -> None:
        plant, ctx = self._plant, self._context
        n = plant.num_positions()
        x = self.state_port.Eval(context)
        q, v = x[:n], x[n:]
        q_ref = self.q_ref_port.Eval(context)
        plant.SetPositions(self._ref_context, q_ref)
        X_ref = plant.CalcRelativeTransform(self._ref_context, self._world, self._tcp)
        plant.SetPositionsAndVelocities(ctx, x)
        X = plant.CalcRelativeTransform(ctx, self._world, self._tcp)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._tcp, np.zeros(3),
                                              self._world, self._world)
        R_err = X_ref.rotation() @ X.rotation().inverse()
        aa = R_err.ToAngleAxis()
        error = np.concatenate([aa.axis() * aa.angle(), X_ref.translation() - X.translation()])
        wrench = self._k @ error + self._d @ (J @ (self.v_ref_port.Eval(context) - v))
        M = plant.CalcMassMatrix(ctx)
        M_inv = np.linalg.inv(M)
        lam = np.linalg.inv(J @ M_inv @ J.T + 1e-6 * np.eye(6))
        J_bar = M_inv @ J.T @ lam
        null = np.eye(n) - J.T @ J_bar.T
        tau_null = null @ (self._k_null * (q_ref - q) - self._d_null * v)
        # Bias term C(q,v)v enters the dynamics as M vdot + C v = tau + tau_g, so compensate both.
        tau = J.T @ wrench + tau_null + plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
        output.SetFromVector(np.clip(tau, -self._limits, self._limits))


def make_diff_ik(control_plant: MultibodyPlant, tcp_frame_name: str, time_step: float,
                 nominal_q: np.ndarray, max_speed: float = 1.0) -> DifferentialInverseKinematicsIntegrator:
    """Differential IK from commanded TCP pose (in world) to joint positions within the Panda's limits and
    a TCP speed limit (m/s)."""
    n = control_plant.num_positions()
    params = DifferentialInverseKinematicsParameters(n, n)
    params.set_time_step(time_step)
    params.set_joint_position_limits((control_plant.GetPositionLowerLimits(),
                                      control_plant.GetPositionUpperLimits()))
    v_max = control_plant.GetVelocityUpperLimits()
    params.set_joint_velocity_limits((-v_max, v_max))
    params.set_nominal_joint_position(nominal_q)
    params.set_joint_centering_gain(0.5 * np.eye(n))
    params.set_end_effector_translational_velocity_limits([-max_speed] * 3, [max_speed] * 3)
    return DifferentialInverseKinematicsIntegrator(
        control_plant, control_plant.world_frame(), control_plant.GetFrameByName(tcp_frame_name),
        time_step, params)


class HandDriver(LeafSystem):
    """Width command -> desired finger state for the plant's PD-controlled finger actuators (the plant
    clamps their effort to the grasp force, like the Franka Hand's force-limited grasp). Also outputs
    the measured width."""

    def __init__(self):
        super().__init__()
        self.width_port = self.DeclareVectorInputPort("width_commanded", 1)
        self.state_port = self.DeclareVectorInputPort("finger_state", 4)
        self.DeclareVectorOutputPort("desired_state", 4, self._calc_desired)
        self.DeclareVectorOutputPort("width_measured", 1, self._calc_width)

    def _calc_desired(self, context: Context, output: BasicVector) -> None:
        half = 0.5 * float(np.clip(self.width_port.Eval(context)[0], 0.0, 0.08))
        output.SetFromVector([half, half, 0.0, 0.0])

    def _calc_width(self, context: Context, output: BasicVector) -> None:
        q = self.state_port.Eval(context)
        output.SetFromVector([q[0] + q[1]])


class StateSplitter(LeafSystem):
    """Splits a [q; v] state vector into position and velocity outputs."""

    def __init__(self, n: int):
        super().__init__()
        self._n = n
        port = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("position", n, lambda c, o: o.SetFromVector(port.Eval(c)[:n]))
        self.DeclareVectorOutputPort("velocity", n, lambda c, o: o.SetFromVector(port.Eval(c)[n:]))
