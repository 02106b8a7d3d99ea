"""Motion primitives (paper, Motion Primitives): from a pixel and parameters to the poses the TCP passes.

* Grasp (x, y, pitch, yaw, width), roll 0, z from the heightmap: pre-pose 10 cm above the target
  (:data:`APPROACH`), descend to z (stopping early on contact), close, lift 20 cm.
* Shift (x, y, roll, pitch, yaw, distance, direction), fingers closed: pre-pose, descend to z, push
  ``distance`` horizontally in ``direction``, lift.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from pydrake.all import RigidTransform, RotationMatrix

from picking import action_space as A
from picking.action_space import Primitive

if TYPE_CHECKING:
    from picking.validation import Validation

APPROACH_DISTANCE = 0.10  # m between the pre-pose and the target
# How the hand reaches the target (paper: "moved to a point above the target position ... then lowered"):
# "vertical" puts the pre-pose straight above the target, with the target's orientation, and descends
# vertically; "tool_axis" (ours before) came in along the tilted tool axis, which at a wall pushed the object
# into the wall before a shift could drag it off.
APPROACHES = ("vertical", "tool_axis")
APPROACH = "vertical"
LIFT_HEIGHT = 0.20  # m (paper: lifted 20 cm)
SHIFT_LIFT = 0.06  # m, retreat after a push
DESCEND_SPEED = 0.40  # m/s, peak (minimum-jerk profiles)
PUSH_SPEED = 0.25  # m/s, peak
LIFT_SPEED = 0.80  # m/s, peak
CLOSE_TIME = 0.30  # s the hand gets to close on an object
SHIFT_MOVED_CELLS = 8  # a shift counts as effective when at least this many mask cells changed
CONTACT_ERROR = 0.008  # m of TCP lag behind a stalled reference that counts as contact (stop descending)


# Who chose an action (``Action.source``); evaluation counts actions per source (``actions_by_source``).
# hybrid SAC's greedy decision tags where the chosen parameters came from: "actor" (the actor's own
# parameters, or its Gaussian's samples while exploring), "grid" (a fixed set of parameters the critic
# scored: the critic search's grid, the orientation search's tilts and yaws around the actor's pose),
# "sampled" (uniformly sampled parameters the critic ranked when nothing else on the objects passed,
# ``stuck_samples``), "heuristic_pose" (a candidate pose the heuristic proposed and the critic ranked);
# "heuristic" is a decision the heuristic made (the heuristic policy itself, a learned policy's handoff, an
# exploration step).
SOURCES = ("actor", "grid", "sampled", "heuristic_pose", "heuristic", "berscheid", "random", "script")
FROM_HEURISTIC = ("heuristic", "heuristic_pose")  # the sources that take something from the heuristic


@dataclasses.dataclass
class Action:
    """A policy's decision: the primitive, the heightmap pixel and normalized parameters in [-1, 1]."""

    primitive: Primitive
    row: int
    col: int
    params: np.ndarray  # normalized, length ACTION_DIMS[primitive]
    q_value: float | None = None  # the policy's Q for this action, when it has one
    source: str = "actor"  # who chose it, one of SOURCES
    # Why a policy handed this decision to another source (the heuristic), for people reading the session.
    why: str = dataclasses.field(default="", compare=False)
    # The exact check's answer (picking.validation.Validator.check sets it), valid while the action's values and
    # the heightmap it was checked against are the same; the env then runs the plan without checking again.
    validation: Validation | None = dataclasses.field(default=None, repr=False, compare=False)

    def physical(self) -> dict[str, float]:
        values = A.denormalize(self.primitive, self.params)
        return {p.name: float(v) for p, v in zip(A.PARAMETERS[self.primitive], values)}

    def describe(self) -> str:
        units = {"rad": lambda v: f"{np.degrees(v):+.0f}deg", "m": lambda v: f"{100 * v:.1f}cm"}
        parts = [f"{p.name}={units[p.unit](v)}" for p, v in
                 zip(A.PARAMETERS[self.primitive], A.denormalize(self.primitive, self.params))]
        return f"{self.primitive.name.lower()} @({self.row},{self.col}) " + " ".join(parts)


@dataclasses.dataclass
class Plan:
    """Poses (TCP in world) a primitive passes through, and its finger opening."""

    primitive: Primitive
    pre: RigidTransform  # above the target along the approach axis
    target: RigidTransform  # where the descent ends
    end: RigidTransform  # after the lift (grasp) or the push (shift)
    retreat: RigidTransform  # where the primitive ends
    width: float  # finger opening during the approach, m
    params: dict[str, float]

    def waypoints(self) -> list[RigidTransform]:
        return [self.pre, self.target, self.end, self.retreat]

    def half_turned(self) -> Plan:
        """The same gripper poses turned half a turn about the tool axis (the camera on the other side)."""
        half = RigidTransform(RotationMatrix.MakeZRotation(np.pi))
        return dataclasses.replace(self, pre=self.pre @ half, target=self.target @ half, end=self.end @ half,
                                   retreat=self.retreat @ half)


def target_height(heightmap: np.ndarray, row: int, col: int, depth: float, floor: float = A.MIN_TCP_HEIGHT) -> float:
    """z of the TCP (above the table): the local top surface minus ``depth``, never below ``floor`` (the
    lowest height at which the fingertips clear the floor, :func:`picking.action_space.min_tcp_height`)."""
    r0, r1 = max(row - A.HEIGHT_WINDOW, 0), row + A.HEIGHT_WINDOW + 1
    c0, c1 = max(col - A.HEIGHT_WINDOW, 0), col + A.HEIGHT_WINDOW + 1
    top = float(heightmap[3, r0:r1, c0:c1].max())
    return max(top - depth, floor)


def approach_offsets(R: np.ndarray) -> np.ndarray:
    """Pre-pose minus target position (..., 3) for gripper rotations ``R`` (..., 3, 3), by the module's
    :data:`APPROACH` (read at call time, so the plan and both checks always agree)."""
    if APPROACH not in APPROACHES:
        raise ValueError(f"primitives.APPROACH must be one of {APPROACHES}, got {APPROACH!r}")
    R = np.asarray(R, dtype=np.float64)
    if APPROACH == "vertical":
        return np.broadcast_to(np.array([0.0, 0.0, APPROACH_DISTANCE]), R.shape[:-1]).copy()
    return -APPROACH_DISTANCE * R[..., :, 2]  # back along tool z, the approach direction


def plan(action: Action, heightmap: np.ndarray, X_W_bin: RigidTransform) -> Plan:
    """Turns an action into TCP poses in the world frame (z read from the heightmap)."""
    prim = Primitive(action.primitive)
    values = A.denormalize(prim, action.params)
    named = {p.name: float(v) for p, v in zip(A.PARAMETERS[prim], values)}
    x, y = A.pixel_to_xy(action.row, action.col)
    if prim == Primitive.GRASP:
        roll, pitch, yaw, width, depth = 0.0, named["pitch"], named["yaw"], named["width"], A.GRASP_DEPTH
    else:
        roll, pitch, yaw, width, depth = named["roll"], named["pitch"], named["yaw"], 0.0, A.SHIFT_DEPTH
    R = RotationMatrix(A.gripper_rotation(roll, pitch, yaw))
    z = target_height(heightmap, action.row, action.col, depth, float(A.min_tcp_height(R.matrix(), width)))
    p_target = X_W_bin @ np.array([x, y, 0.0])
    p_target[2] = z  # heights are above the table, which is world z = 0
    return plan_at(prim, R, p_target, width, named)


def push_offsets(distance, direction) -> np.ndarray:
    """A shift's push from target to end (m, world; the hand keeps its height): (3,), or (N, 3) for arrays."""
    distance, direction = np.asarray(distance, float), np.asarray(direction, float)
    return np.stack([distance * np.cos(direction), distance * np.sin(direction), np.zeros_like(direction)], -1)


def plan_at(primitive: Primitive, R: RotationMatrix, p_target: np.ndarray, width: float,
            named: dict[str, float]) -> Plan:
    """The waypoints of a primitive with the gripper at rotation ``R`` and the TCP target at ``p_target``
    (world); a shift reads its ``distance`` and ``direction`` from ``named``."""
    prim = Primitive(primitive)
    target = RigidTransform(R, p_target)
    pre = RigidTransform(R, p_target + approach_offsets(R.matrix()))
    if prim == Primitive.GRASP:
        end = RigidTransform(R, p_target + [0.0, 0.0, LIFT_HEIGHT])
        retreat = end
    else:
        end = RigidTransform(R, p_target + push_offsets(named["distance"], named["direction"]))
        retreat = RigidTransform(R, end.translation() + [0.0, 0.0, SHIFT_LIFT])
    return Plan(prim, pre, target, end, retreat, width, named)


def interpolate(X_a: RigidTransform, X_b: RigidTransform, s: float) -> RigidTransform:
    """Straight-line position and slerped orientation between two poses, s in [0, 1]."""
    q = X_a.rotation().ToQuaternion().slerp(s, X_b.rotation().ToQuaternion())
    return RigidTransform(RotationMatrix(q), (1 - s) * X_a.translation() + s * X_b.translation())
