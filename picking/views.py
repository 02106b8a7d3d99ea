"""Images for people: an overview render of the cell and a colour map of depth."""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.all import (
    CameraInfo,
    ClippingRange,
    ColorRenderCamera,
    RenderCameraCore,
    RigidTransform,
    RotationMatrix,
)

from picking.cell import RENDERER
from picking.station import PickingStation


def look_at(eye: np.ndarray, target: np.ndarray) -> RigidTransform:
    """Camera pose (+Z forward, +X right, +Y down) at ``eye`` looking at ``target`` with world z up."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), eye)


def overview_image(station: PickingStation, width: int = 960, height: int = 720,
                   eye=(1.4, -1.0, 1.0), target=(0.35, 0.15, 0.1)) -> np.ndarray:
    """Renders the whole cell from a fixed viewpoint through SceneGraph (no extra sensor needed)."""
    core = RenderCameraCore(RENDERER, CameraInfo(width, height, np.radians(45.0)), ClippingRange(0.05, 10.0),
                            RigidTransform())
    query = station.output("render_query_object")
    image = query.RenderColorImage(ColorRenderCamera(core), station.scene_graph.world_frame_id(),
                                   look_at(np.array(eye, float), np.array(target, float)))
    return np.array(image.data, copy=True)[:, :, :3]


def depth_to_colormap(depth: np.ndarray) -> np.ndarray:
    """BGR colour map of a depth image; pixels with no depth are black."""
    valid = np.isfinite(depth) & (depth > 0)
    out = np.zeros(depth.shape + (3,), np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        scaled = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        out = cv2.applyColorMap((255 * (1 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)
        out[~valid] = 0
    return out
