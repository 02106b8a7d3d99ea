"""Geometry of the batch check (:class:`picking.validation.Validator`): points on collision shapes (and the
sixth link's per joint-7 angle), the half turn, rigid transforms of point sets, vectorized gripper rotations
and the heightmap's padded and windowed heights."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from pydrake.all import Box, Capsule, Cylinder, RigidTransform, Sphere


def shape_points(shape, X_BG: RigidTransform, spacing: float = 0.03) -> np.ndarray:
    """Points on the surface of a collision shape, in its body frame."""
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        axes = [np.linspace(-h, h, max(2, int(np.ceil(2 * h / spacing)) + 1)) for h in half]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        on_surface = np.any(np.isclose(np.abs(grid), half, atol=1e-9), axis=1)
        pts = grid[on_surface]
    elif isinstance(shape, (Cylinder, Capsule)):
        r, length = shape.radius(), shape.length()
        theta = np.linspace(0, 2 * np.pi, max(12, int(np.ceil(2 * np.pi * r / spacing))), endpoint=False)
        zs = np.linspace(-length / 2, length / 2, max(2, int(np.ceil(length / spacing)) + 1))
        pts = [[r * np.cos(t), r * np.sin(t), z] for z in zs for t in theta]
        # The ends too: a cylinder's flat faces and a capsule's half spheres, as rings.
        n_rings = max(1, int(np.ceil(r / spacing)) - 1)
        for side in (1.0, -1.0):
            if isinstance(shape, Capsule):
                angles = np.linspace(0.0, np.pi / 2, n_rings + 2)[1:-1]
                rings = [(r * np.cos(a), length / 2 + r * np.sin(a)) for a in angles]
                tip = length / 2 + r
            else:
                rings = [(r * (1 - k / (n_rings + 1)), length / 2) for k in range(1, n_rings + 1)]
                tip = length / 2
            pts += [[rho * np.cos(t), rho * np.sin(t), side * z] for rho, z in rings for t in theta]
            pts.append([0.0, 0.0, side * tip])
        pts = np.array(pts)
    elif isinstance(shape, Sphere):
        r = shape.radius()
        pts = np.array([[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0], [0, 0, r], [0, 0, -r]])
    else:
        return np.zeros((0, 3))
    return (X_BG.rotation().matrix() @ pts.T).T + X_BG.translation()


HALF_TURN = np.diag([-1.0, -1.0, 1.0])  # about the tool axis: the hand's other yaw branch (Plan.half_turned)
HALF_TURN_FLIP = np.diag(HALF_TURN).astype(np.float32)  # the same on float32 points (rows): x and y negated


def half_turn_symmetric(points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """(P,) bool: the points (P, 3) (TCP frame) that the half turn maps onto a point of the set (to within
    ``tolerance`` m); together they are a set the half turn maps onto itself."""
    turned = points @ HALF_TURN
    return np.abs(points[:, None, :] - turned[None, :, :]).max(-1).min(1) < tolerance


def sixth_link_points(plant, inspector, arm, joint7, tcp, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points on the sixth link's collision shapes in the ``tcp`` frame, per angle of ``joint7`` (a table
    over the joint's range, 1 degree apart, the other joints at ``q``): the links after it are rigid with the
    hand, so joint 7 alone poses it against the hand. The link most often met against the near wall
    (:meth:`picking.validation.Validator.reachable`). Returns the angles and the (angles, P, 3) points."""
    link6 = joint7.parent_body()
    # 1 cm apart: the link meets a wall's top edge at a corner, a few millimetres deep
    pts_L6 = np.vstack([shape_points(inspector.GetShape(g), inspector.GetPoseInFrame(g), spacing=0.01)
                        for g in plant.GetCollisionGeometriesForBody(link6)])
    angles = np.arange(joint7.position_lower_limits()[0], joint7.position_upper_limits()[0] + 1e-9, np.radians(1.0))
    ctx = plant.CreateDefaultContext()
    q = np.array(q, float)
    table = []
    for angle in angles:
        q[6] = angle
        plant.SetPositions(ctx, arm, q)
        X_TL = tcp.CalcPoseInWorld(ctx).inverse() @ plant.EvalBodyPoseInWorld(ctx, link6)
        table.append((X_TL.rotation().matrix() @ pts_L6.T).T + X_TL.translation())
    return angles, np.array(table, np.float32)


def transform(X: RigidTransform, pts: np.ndarray) -> np.ndarray:
    return (X.rotation().matrix() @ pts.T).T + X.translation()


def rotations(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Vectorized :func:`picking.action_space.gripper_rotation`: Rz(yaw) Ry(pitch) Rx(roll) diag(1, -1, -1).
    Rz Ry is written out (each entry one product, so exactly what the matrix product gives) and only the
    product with Rx, whose entries are sums, stays a matmul: the same numbers, about twice as fast."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    n = len(roll)
    rz_ry, rx = np.empty((n, 3, 3)), np.zeros((n, 3, 3))
    rz_ry[:, 0, 0], rz_ry[:, 0, 1], rz_ry[:, 0, 2] = cy * cp, -sy, cy * sp
    rz_ry[:, 1, 0], rz_ry[:, 1, 1], rz_ry[:, 1, 2] = sy * cp, cy, sy * sp
    rz_ry[:, 2, 0], rz_ry[:, 2, 1], rz_ry[:, 2, 2] = -sp, 0.0, cp
    rx[:, 0, 0], rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = 1.0, cr, -sr, sr, cr
    R = rz_ry @ rx
    R[:, :, 1:] *= -1.0  # @ diag(1, -1, -1)
    return R


def padded_height(heightmap: np.ndarray) -> np.ndarray:
    """The height channel with a border of -inf (outside the map nothing is seen), float32."""
    return np.pad(heightmap[3].astype(np.float32), 1, constant_values=-np.inf)


def window_max(height: np.ndarray, k: int) -> np.ndarray:
    return cv2.dilate(height.astype(np.float32), np.ones((2 * k + 1, 2 * k + 1), np.uint8))


@dataclasses.dataclass
class CandidatePoses:
    """Many candidates of one primitive as poses: pixels (N, 2), normalized and physical parameters (N, dims),
    the gripper's roll, pitch, yaw (N,) and rotation (N, 3, 3), finger opening (N,), TCP target in world (N, 3)."""

    pixels: np.ndarray
    params: np.ndarray
    values: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    R: np.ndarray
    widths: np.ndarray
    p_target: np.ndarray
