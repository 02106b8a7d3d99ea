"""The robot, apart from any station: the Panda's 7-DoF control model, its IK, postures and hand limits.

Used by the validator, the stations (simulated or real) and their drivers alike, so the robot side of the
cell is defined once: ``make_control_plant`` (arm + hand with the fingers welded open + camera),
``solve_arm_ik`` (one frame pose within the joint limits, close to a nominal posture), ``READY_Q`` and
the observation pose over the source bin.
"""

from __future__ import annotations

import numpy as np
from pydrake.all import InverseKinematics, MultibodyPlant, RigidTransform, RotationMatrix, Solve

from picking.cell import add_cell
from picking.scenario import Scenario

READY_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # Franka's "ready" posture
HAND_OPEN = 0.08  # m, the Franka Hand's full opening
IK_LIMIT_MARGIN = 0.05  # rad an IK solution keeps from every joint limit, so differential IK has room to move
MAX_JOINT_STEP = 0.6  # rad: a larger jump between neighbouring waypoints is not a continuous joint path


def make_control_plant(scenario: Scenario) -> MultibodyPlant:
    """Arm + hand (fingers welded open) + camera: the 7-DoF model the drivers and IK use."""
    plant = MultibodyPlant(0.0)
    add_cell(plant, scenario, robot_only=True, weld_fingers_at=0.04)
    plant.Finalize()
    return plant


def observation_camera_pose(X_W_source_bin: RigidTransform, height: float) -> RigidTransform:
    """Camera straight above the source bin centre, looking down, image width along the bin's 40 cm side
    (image x towards world -y, image y towards world -x: the orientation of the Panda's ready posture)."""
    R_WC = RotationMatrix(np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))
    return RigidTransform(R_WC, X_W_source_bin.translation() + [0.0, 0.0, height])


def solve_arm_ik(plant: MultibodyPlant, frame_name: str, X_WF: RigidTransform, q_guess: np.ndarray,
                 q_nominal: np.ndarray | None = None, limit_margin: float = 0.0,
                 position_tolerance: float = 1e-4, angle_tolerance: float = 1e-3) -> np.ndarray | None:
    """Global IK of one frame pose on the 7-DoF control plant; None when it fails.

    The solution stays ``limit_margin`` inside the joint limits (room for differential IK to move on) and
    as close as it can to ``q_nominal`` (default: the guess), so consecutive waypoints give a continuous
    joint path."""
    ik = InverseKinematics(plant, with_joint_limits=False)
    frame = plant.GetFrameByName(frame_name)
    p = X_WF.translation()
    ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), p - position_tolerance,
                             p + position_tolerance)
    ik.AddOrientationConstraint(frame, RotationMatrix(), plant.world_frame(), X_WF.rotation(), angle_tolerance)
    prog = ik.get_mutable_prog()
    q = ik.q()
    prog.AddBoundingBoxConstraint(plant.GetPositionLowerLimits() + limit_margin,
                                  plant.GetPositionUpperLimits() - limit_margin, q)
    prog.AddQuadraticErrorCost(np.eye(len(q_guess)), q_guess if q_nominal is None else q_nominal, q)
    prog.SetInitialGuess(q, q_guess)
    result = Solve(prog)
    return result.GetSolution(q) if result.is_success() else None
