"""From the wrist camera to the policy's state: point cloud in the robot base frame, then a 4-channel
orthographic heightmap (R, G, B, height above the table) over the source bin at 5 mm per cell, and a
change-detection object mask against an empty-bin reference (paper: Method, Exploration Heuristics).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from pydrake.all import RigidTransform

from picking.action_space import BIN_INNER_SIZE, HEIGHTMAP_SHAPE, RESOLUTION
from picking.scenario import DepthNoise

MASK_HEIGHT_THRESHOLD = 0.006  # m above the empty-bin reference that counts as an object
MASK_COLOR_THRESHOLD = 60  # summed RGB difference (0-765) that counts as an object on low objects


@dataclasses.dataclass
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_depth_camera(cls, depth_camera) -> Intrinsics:
        k = depth_camera.core().intrinsics()
        return cls(k.width(), k.height(), k.focal_x(), k.focal_y(), k.center_x(), k.center_y())


@dataclasses.dataclass
class Observation:
    """What the policy sees after one capture."""

    heightmap: np.ndarray  # (4, 60, 80) float32: R, G, B in [0, 1], height above the table in m
    valid: np.ndarray  # (60, 80) bool: cells that at least one point fell into (others are filled)
    mask: np.ndarray  # (60, 80) bool: change-detection object mask
    rgb: np.ndarray  # (H, W, 3) uint8 wrist image
    depth: np.ndarray  # (H, W) float32 metres, 0 where there is no depth
    X_WC: RigidTransform  # camera pose at capture
    points: np.ndarray  # (N, 3) float32 point cloud in the world (robot base) frame
    colors: np.ndarray  # (N, 3) uint8


def add_depth_noise(depth: np.ndarray, noise: DepthNoise, rng: np.random.Generator) -> np.ndarray:
    """D415-like noise: Gaussian error growing with depth squared, and dropped pixels (holes)."""
    if not noise.enabled:
        return depth
    out = depth + rng.normal(size=depth.shape).astype(np.float32) * noise.stddev_at_1m * depth ** 2
    out[rng.uniform(size=depth.shape) < noise.hole_fraction] = 0.0
    return out.astype(np.float32)


def depth_to_points(depth: np.ndarray, rgb: np.ndarray, intrinsics: Intrinsics,
                    X_WC: RigidTransform) -> tuple[np.ndarray, np.ndarray]:
    """Back-projects valid depth pixels into world-frame points with their colours."""
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[v, u].astype(np.float64)
    p_C = np.stack([(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z])
    p_W = X_WC.rotation().matrix() @ p_C + X_WC.translation()[:, None]
    return p_W.T.astype(np.float32), rgb[v, u]


def project_heightmap(points_W: np.ndarray, colors: np.ndarray, X_W_bin: RigidTransform,
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Orthographic projection onto the bin's 5 mm grid, highest point per cell.

    Returns the (4, 60, 80) heightmap and the (60, 80) mask of cells that received a point; cells with no
    point are filled from their nearest neighbours (inpainting), so the map has no holes.
    """
    rows, cols = HEIGHTMAP_SHAPE
    p_B = (points_W - X_W_bin.translation()[None, :]) @ X_W_bin.rotation().matrix()
    i = np.floor((p_B[:, 0] + BIN_INNER_SIZE[0] / 2) / RESOLUTION).astype(np.int64)
    j = np.floor((p_B[:, 1] + BIN_INNER_SIZE[1] / 2) / RESOLUTION).astype(np.int64)
    # Points on the walls' inner faces sit exactly on the grid border; keep them out of the edge cells.
    inside = (np.abs(p_B[:, 0]) < BIN_INNER_SIZE[0] / 2 - 1e-3) & (np.abs(p_B[:, 1]) < BIN_INNER_SIZE[1] / 2 - 1e-3)
    keep = inside & (i >= 0) & (i < rows) & (j >= 0) & (j < cols) & (p_B[:, 2] < 0.5)
    cell = i[keep] * cols + j[keep]
    z = points_W[keep, 2]  # height above the table (the world z = 0 plane is the table top)
    rgb = colors[keep]
    # Sort by cell then height; the last point of each cell is its highest.
    order = np.lexsort((z, cell))
    cell, z, rgb = cell[order], z[order], rgb[order]
    last = np.r_[cell[1:] != cell[:-1], True] if len(cell) else np.zeros(0, bool)
    height = np.zeros(rows * cols, np.float32)
    color = np.zeros((rows * cols, 3), np.uint8)
    valid = np.zeros(rows * cols, bool)
    height[cell[last]] = z[last]
    color[cell[last]] = rgb[last]
    valid[cell[last]] = True
    height, color, valid = height.reshape(rows, cols), color.reshape(rows, cols, 3), valid.reshape(rows, cols)
    if valid.any() and not valid.all():
        holes = (~valid).astype(np.uint8)
        height = cv2.inpaint(height, holes, 2, cv2.INPAINT_NS)
        color = cv2.inpaint(color, holes, 2, cv2.INPAINT_NS)
    heightmap = np.concatenate([color.transpose(2, 0, 1).astype(np.float32) / 255.0, height[None]], axis=0)
    return heightmap.astype(np.float32), valid


def object_mask(heightmap: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Change detection against the empty-bin heightmap: cells notably higher, or notably different in
    colour, than the empty bin; a small opening removes single-cell noise."""
    height_change = heightmap[3] - reference[3] > MASK_HEIGHT_THRESHOLD
    color_change = np.abs(heightmap[:3] - reference[:3]).sum(axis=0) * 255.0 > MASK_COLOR_THRESHOLD
    mask = (height_change | color_change).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    return mask.astype(bool)


def object_pixels(mask: np.ndarray | None, margin_cells: int = 1) -> np.ndarray | None:
    """Where a policy looks first: the change-detection mask grown by ``margin_cells`` (a grasp or push
    next to an object's edge still touches it); None when the mask shows no object."""
    if mask is None or not mask.any():
        return None
    if margin_cells <= 0:
        return mask.astype(bool)
    kernel = np.ones((2 * margin_cells + 1, 2 * margin_cells + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def bootstrap_masks(mask: np.ndarray, margin_cells: int = 1) -> np.ndarray:
    """(2, H, W) bool, one per primitive: where a replay transition's bootstrap max over s' looks (the
    grown object mask, as the decision ranks them first); all False when s' shows no object."""
    grown = object_pixels(mask, margin_cells)
    return np.zeros((2, *mask.shape), bool) if grown is None else np.stack([grown, grown])


def make_observation(capture: dict, intrinsics: Intrinsics, X_W_bin: RigidTransform,
                     reference: np.ndarray | None) -> Observation:
    points, colors = depth_to_points(capture["depth"], capture["rgb"], intrinsics, capture["X_WC"])
    heightmap, valid = project_heightmap(points, colors, X_W_bin)
    mask = object_mask(heightmap, reference) if reference is not None else np.zeros(HEIGHTMAP_SHAPE, bool)
    depth = np.where(np.isfinite(capture["depth"]), capture["depth"], 0.0).astype(np.float32)
    return Observation(heightmap, valid, mask, capture["rgb"], depth, capture["X_WC"], points, colors)
