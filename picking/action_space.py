"""The one place where the primitives' parameters, their ranges and the heightmap grid are defined.

Conventions (shared by perception, primitives, policies and augmentation):

* Heightmap grid: ``HEIGHTMAP_SHAPE = (60, 80)`` cells of ``RESOLUTION`` = 5 mm over the source bin's
  inner area (30 x 40 cm). Row ``i`` runs along the bin frame's +x axis, column ``j`` along its +y axis;
  cell centres are at ``x = -0.15 + (i + 0.5) * 0.005``, ``y = -0.20 + (j + 0.5) * 0.005`` in the bin
  frame, whose origin is the centre of the inner floor. The bin frame is axis-aligned with the world
  (only translated), so an angle about world z is the same angle in the bin frame and in index space
  (row, col) = (x, y).
* Gripper orientation: ``R_WG = Rz(yaw) @ Ry(pitch) @ Rx(roll) @ R_DOWN`` where ``R_DOWN = RotX(pi)``
  makes the tool z axis point down (the approach direction) and the fingers close along tool y.
  The hand is symmetric under a half turn about its own z axis, so
  ``(roll, pitch, yaw)`` and ``(-roll, -pitch, yaw + pi)`` are the same gripper pose; yaw is kept in
  [-pi/2, pi/2) with :func:`wrap_yaw`.
* Policies output every continuous parameter normalized to [-1, 1]; :func:`denormalize` maps them onto
  the physical range below and :func:`normalize` back.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

RESOLUTION = 0.005  # m per heightmap cell (paper: 5 x 5 mm)
BIN_INNER_SIZE = (0.30, 0.40)  # m, inner x and y extent of each bin
HEIGHTMAP_SHAPE = (int(round(BIN_INNER_SIZE[0] / RESOLUTION)), int(round(BIN_INNER_SIZE[1] / RESOLUTION)))


class Primitive(enum.IntEnum):
    GRASP = 0
    SHIFT = 1


@dataclasses.dataclass(frozen=True)
class ParameterRange:
    name: str
    low: float
    high: float
    unit: str
    doc: str


# x, y come from the chosen pixel and z from the heightmap, so they are not network outputs.
GRASP_PARAMETERS: tuple[ParameterRange, ...] = (
    ParameterRange("pitch", -math.radians(40), math.radians(40), "rad", "tilt about the world y axis after yaw"),
    ParameterRange("yaw", -math.pi / 2, math.pi / 2, "rad", "rotation about world z; the hand is symmetric"),
    ParameterRange("width", 0.03, 0.08, "m", "finger opening before closing (Franka Hand: 0-8 cm)"),
)
SHIFT_PARAMETERS: tuple[ParameterRange, ...] = (
    ParameterRange("roll", -math.radians(30), math.radians(30), "rad", "tilt about the tool x axis"),
    ParameterRange("pitch", -math.radians(30), math.radians(30), "rad", "tilt about the world y axis after yaw"),
    ParameterRange("yaw", -math.pi / 2, math.pi / 2, "rad", "rotation about world z; the hand is symmetric"),
    ParameterRange("distance", 0.02, 0.10, "m", "length of the horizontal push"),
    ParameterRange("direction", -math.pi, math.pi, "rad", "push direction, angle about world z from +x"),
)
PARAMETERS = {Primitive.GRASP: GRASP_PARAMETERS, Primitive.SHIFT: SHIFT_PARAMETERS}
ACTION_DIMS = {p: len(v) for p, v in PARAMETERS.items()}

# Indices of the angles that a rotation of the scene about z shifts (used by augmentation).
YAW_INDEX = {Primitive.GRASP: 1, Primitive.SHIFT: 2}
DIRECTION_INDEX = {Primitive.SHIFT: 4}
ROLL_PITCH_INDEX = {Primitive.GRASP: (None, 0), Primitive.SHIFT: (0, 1)}

# How the target height is read from the heightmap (paper: z^g, z^s from the heightmap at (x, y)).
GRASP_DEPTH = 0.02  # m, TCP (between the fingertips) goes this far below the local top surface
SHIFT_DEPTH = 0.005  # m, a shift presses this far below the surface it lands on
MIN_TCP_HEIGHT = 0.013  # m above the bin floor: the fingertips reach 1 cm below the TCP, so they clear it by 3 mm
# The fingertips' outer corners in the TCP frame (Franka Hand fingers, models/panda/panda_hand.sdf): they reach
# FINGERTIP_REACH beyond the TCP along the approach, +-FINGERTIP_HALF_THICKNESS along tool x, and
# FINGERTIP_OUTER beyond half the opening along tool y. A tilted hand lowers one corner, so the TCP goes
# higher to keep it FLOOR_CLEARANCE off the floor (ours: a fixed floor let tilted fingertips dig in).
FINGERTIP_REACH = 0.010
FINGERTIP_HALF_THICKNESS = 0.010
FINGERTIP_OUTER = 0.020
FLOOR_CLEARANCE = MIN_TCP_HEIGHT - FINGERTIP_REACH
HEIGHT_WINDOW = 2  # cells; z is read as the max height within +-HEIGHT_WINDOW cells


def _ranges(primitive: Primitive) -> tuple[np.ndarray, np.ndarray]:
    spec = PARAMETERS[Primitive(primitive)]
    return np.array([p.low for p in spec]), np.array([p.high for p in spec])


def denormalize(primitive: Primitive, normalized: np.ndarray) -> np.ndarray:
    """Maps policy outputs in [-1, 1] (clipped) onto physical parameter values."""
    low, high = _ranges(primitive)
    u = np.clip(np.asarray(normalized, dtype=np.float64), -1.0, 1.0)
    return low + (u + 1.0) * 0.5 * (high - low)


def normalize(primitive: Primitive, values: np.ndarray) -> np.ndarray:
    """Maps physical parameter values onto [-1, 1]; the inverse of :func:`denormalize`."""
    low, high = _ranges(primitive)
    return np.clip(2.0 * (np.asarray(values, dtype=np.float64) - low) / (high - low) - 1.0, -1.0, 1.0)


def wrap_angle(angle: float) -> float:
    """Wraps an angle into [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def wrap_yaw(yaw: float, roll: float = 0.0, pitch: float = 0.0) -> tuple[float, float, float]:
    """Brings yaw into [-pi/2, pi/2) using the hand's half-turn symmetry; returns (yaw, roll, pitch)."""
    yaw = wrap_angle(yaw)
    if yaw >= math.pi / 2:
        return yaw - math.pi, -roll, -pitch
    if yaw < -math.pi / 2:
        return yaw + math.pi, -roll, -pitch
    return yaw, roll, pitch


def wrap_yaws(yaw: np.ndarray, roll: np.ndarray, pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`wrap_yaw` on arrays, element by element the same numbers."""
    yaw = (np.asarray(yaw, dtype=np.float64) + math.pi) % (2 * math.pi) - math.pi
    turned = (yaw >= math.pi / 2) | (yaw < -math.pi / 2)
    yaw = np.where(yaw >= math.pi / 2, yaw - math.pi, np.where(yaw < -math.pi / 2, yaw + math.pi, yaw))
    return yaw, np.where(turned, -np.asarray(roll), roll), np.where(turned, -np.asarray(pitch), pitch)


def rotate_parameters(primitive: Primitive, values: np.ndarray, theta: float) -> np.ndarray:
    """Physical parameters of the same action after the scene is rotated by ``theta`` about world z."""
    primitive = Primitive(primitive)
    out = np.array(values, dtype=np.float64, copy=True)
    roll_i, pitch_i = ROLL_PITCH_INDEX[primitive]
    yaw_i = YAW_INDEX[primitive]
    roll = out[roll_i] if roll_i is not None else 0.0
    yaw, roll, pitch = wrap_yaw(out[yaw_i] + theta, roll, out[pitch_i])
    out[yaw_i], out[pitch_i] = yaw, pitch
    if roll_i is not None:
        out[roll_i] = roll
    if primitive in DIRECTION_INDEX:
        out[DIRECTION_INDEX[primitive]] = wrap_angle(out[DIRECTION_INDEX[primitive]] + theta)
    return out


def pixel_to_xy(row: float, col: float) -> tuple[float, float]:
    """Centre of heightmap cell (row, col) in the source bin frame, metres."""
    return (-BIN_INNER_SIZE[0] / 2 + (row + 0.5) * RESOLUTION, -BIN_INNER_SIZE[1] / 2 + (col + 0.5) * RESOLUTION)


def xy_to_pixel(x: float, y: float) -> tuple[int, int]:
    """Heightmap cell containing (x, y) in the source bin frame (may lie outside the grid)."""
    return (
        int(math.floor((x + BIN_INNER_SIZE[0] / 2) / RESOLUTION)),
        int(math.floor((y + BIN_INNER_SIZE[1] / 2) / RESOLUTION)),
    )


def min_tcp_height(R: np.ndarray, width: np.ndarray | float) -> np.ndarray:
    """Lowest TCP height (m above the floor) that keeps every fingertip corner FLOOR_CLEARANCE above it, for
    gripper rotations ``R`` (..., 3, 3) and finger openings ``width`` (m); MIN_TCP_HEIGHT for an upright hand."""
    R = np.asarray(R, dtype=np.float64)
    half = np.asarray(width, dtype=np.float64) / 2 + FINGERTIP_OUTER
    sx = np.array([1.0, 1.0, -1.0, -1.0]) * FINGERTIP_HALF_THICKNESS
    sy = np.array([1.0, -1.0, 1.0, -1.0])
    # z of each corner (sx, sy * half, FINGERTIP_REACH) after rotation: R[2, 0] x + R[2, 1] y + R[2, 2] z.
    z = (R[..., 2, 0, None] * sx + R[..., 2, 1, None] * sy * np.asarray(half)[..., None]
         + R[..., 2, 2, None] * FINGERTIP_REACH)
    return np.maximum(FLOOR_CLEARANCE - z.min(-1), MIN_TCP_HEIGHT)


def gripper_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_WG as a 3x3 matrix for the convention in the module docstring."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    r_down = np.diag([1.0, -1.0, -1.0])
    return rz @ ry @ rx @ r_down
