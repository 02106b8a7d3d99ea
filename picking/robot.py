"""The robot, apart from any station: the Panda's 7-DoF control model, its IK, postures and hand limits.

Used by the validator, the stations (simulated or real) and their drivers alike, so the robot side of the
cell is defined once: ``make_control_plant`` (arm + hand with the fingers welded open + camera),
``ArmIK`` / ``solve_arm_ik`` (one frame pose within the joint limits, close to a nominal posture), ``READY_Q`` and
the observation pose over the source bin.
"""

from __future__ import annotations

import numpy as np
from pydrake.all import ChooseBestSolver, InverseKinematics, MakeSolver, MultibodyPlant, RigidTransform, RotationMatrix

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


class ArmIK:
    """Global IK of one frame's pose on the 7-DoF control plant, within the joint limits (less
    ``limit_margin``, room for differential IK to move on) and as close as it can to a nominal posture.

    One program is kept and only its pose, cost and guess change from call to call (ours): the exact check
    runs several IKs per candidate, and building a fresh InverseKinematics for each cost about a quarter
    of its time. The program is the one a fresh build gives, constraints in the same order, so the
    solutions are the same bit for bit (tests/test_robot_models.py). Not for two threads at once."""

    def __init__(self, plant: MultibodyPlant, frame_name: str, limit_margin: float = 0.0,
                 position_tolerance: float = 1e-4, angle_tolerance: float = 1e-3):
        self._plant, self._position_tolerance, self._angle_tolerance = plant, position_tolerance, angle_tolerance
        self._ik = InverseKinematics(plant, with_joint_limits=False)
        self._frame = plant.GetFrameByName(frame_name)
        self._position = self._ik.AddPositionConstraint(self._frame, np.zeros(3), plant.world_frame(),
                                                        np.zeros(3), np.zeros(3))
        self._orientation = self._orientation_constraint(RotationMatrix())
        self._prog, self._q = self._ik.get_mutable_prog(), self._ik.q()
        self._prog.AddBoundingBoxConstraint(plant.GetPositionLowerLimits() + limit_margin,
                                            plant.GetPositionUpperLimits() - limit_margin, self._q)
        self._cost = self._prog.AddQuadraticErrorCost(np.eye(len(self._q)), np.zeros(len(self._q)), self._q)
        self._solver = MakeSolver(ChooseBestSolver(self._prog))  # what Solve() would choose, chosen once

    def _orientation_constraint(self, R_WF: RotationMatrix):
        return self._ik.AddOrientationConstraint(self._frame, RotationMatrix(), self._plant.world_frame(), R_WF,
                                                 self._angle_tolerance)

    def solve(self, X_WF: RigidTransform, q_guess: np.ndarray, q_nominal: np.ndarray | None = None) -> np.ndarray | None:
        """Joint positions that put the frame at ``X_WF``, closest to ``q_nominal`` (default: the guess)
        and started from ``q_guess``; None when it fails."""
        p = X_WF.translation()
        self._position.evaluator().set_bounds(p - self._position_tolerance, p + self._position_tolerance)
        # The orientation constraint cannot change its target: replaced, it is again the last constraint
        # added, as in a fresh program; the same for the cost.
        self._prog.RemoveConstraint(self._orientation)
        self._orientation = self._orientation_constraint(X_WF.rotation())
        self._prog.RemoveCost(self._cost)
        self._cost = self._prog.AddQuadraticErrorCost(np.eye(len(self._q)), q_guess if q_nominal is None else q_nominal,
                                                      self._q)
        self._prog.SetInitialGuess(self._q, q_guess)
        result = self._solver.Solve(self._prog)
        return result.GetSolution(self._q) if result.is_success() else None


def solve_arm_ik(plant: MultibodyPlant, frame_name: str, X_WF: RigidTransform, q_guess: np.ndarray,
                 q_nominal: np.ndarray | None = None, limit_margin: float = 0.0,
                 position_tolerance: float = 1e-4, angle_tolerance: float = 1e-3) -> np.ndarray | None:
    """One IK of :class:`ArmIK` (a caller that solves many keeps an ArmIK)."""
    return ArmIK(plant, frame_name, limit_margin, position_tolerance, angle_tolerance).solve(X_WF, q_guess, q_nominal)
