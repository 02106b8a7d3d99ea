"""Drake poses and shapes as rerun archetypes, colour maps, and heightmap pixel coordinates."""

from __future__ import annotations

import re
from typing import Any

import cv2
import numpy as np
import rerun as rr

from picking import action_space as A

POINTS_MAX = 20_000
GREY = (150, 150, 150, 255)
AXES_LENGTH = 0.08
MASK_CLASSES = [(0, "background", (30, 30, 30)), (1, "object", (255, 200, 0))]
SCALE_MARGIN = 0.32  # of an image's height: the room under it that its colour scale takes (colour_scale)
REJECTED_BATCH_MAX = 500  # batch checks larger than this (whole maps) are summarized, not drawn


# --------------------------------------------------------------------------- small converters
def _quat_xyzw(R) -> list[float]:
    q = R.ToQuaternion()
    return [q.x(), q.y(), q.z(), q.w()]


def _transform(X, scale: float | None = None) -> rr.Transform3D:
    return rr.Transform3D(translation=X.translation(), quaternion=_quat_xyzw(X.rotation()), scale=scale)


def _sanitize(name: str) -> str:
    name = name.split("::")[-1]
    return re.sub(r"[^A-Za-z0-9_\-]", "_", name) or "geometry"


def _rgba(props) -> tuple[int, int, int, int]:
    if props is None or not props.HasProperty("phong", "diffuse"):
        return GREY
    c = props.GetProperty("phong", "diffuse")
    return tuple(int(round(255 * np.clip(v, 0.0, 1.0))) for v in (c.r(), c.g(), c.b(), c.a()))


def shape_archetype(shape, color) -> Any | None:
    """A rerun archetype for a Drake shape in its own frame (None for unsupported shapes)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere

    if isinstance(shape, Box):
        return rr.Boxes3D(half_sizes=[[shape.width() / 2, shape.depth() / 2, shape.height() / 2]],
                          colors=[color], fill_mode="solid")
    if isinstance(shape, Cylinder):
        return rr.Cylinders3D(lengths=[shape.length()], radii=[shape.radius()], colors=[color],
                              fill_mode="solid")
    if isinstance(shape, Capsule):
        # rerun's capsule runs from the origin along +z; Drake's is centred.
        return rr.Capsules3D(lengths=[shape.length()], radii=[shape.radius()],
                             translations=[[0.0, 0.0, -shape.length() / 2]], colors=[color], fill_mode="solid")
    if isinstance(shape, Sphere):
        return rr.Ellipsoids3D(half_sizes=[[shape.radius()] * 3], colors=[color], fill_mode="solid")
    if isinstance(shape, Ellipsoid):
        return rr.Ellipsoids3D(half_sizes=[[shape.a(), shape.b(), shape.c()]], colors=[color], fill_mode="solid")
    return None


def colorize(values: np.ndarray, lo: float | None = None, hi: float | None = None,
             colormap: int = cv2.COLORMAP_VIRIDIS) -> np.ndarray:
    """(H, W) floats -> (H, W, 3) uint8 RGB; non-finite cells (infeasible) are dark grey."""
    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    out = np.full(values.shape + (3,), 40, np.uint8)
    if finite.any():
        lo = float(values[finite].min()) if lo is None else lo
        hi = float(values[finite].max()) if hi is None else hi
        scaled = np.clip((np.where(finite, values, lo) - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
        bgr = cv2.applyColorMap((255 * scaled).astype(np.uint8), colormap)
        out[finite] = bgr[..., ::-1][finite]
    return out


def colour_scale(lo: float, hi: float, width: float, height: float, colormap: int = cv2.COLORMAP_VIRIDIS,
                 unit: str = "", steps: int = 32, inside: bool = False) -> tuple[rr.Points2D, rr.Points2D]:
    """A colour scale for a ``width`` x ``height`` image in its own 2D space: the bar (``lo`` at the left,
    ``hi`` at the right, colours as :func:`colorize` gives them) and the values at a tenth, the middle and
    nine tenths of it, written at their places on the bar. Under the image; ``inside`` along its bottom
    edge instead, for a view fitted to the image (a camera's pinhole), where anything under it is cut off."""
    # The viewer writes a label under its point: under the bar, or (inside) above it, over the image.
    radius = 0.5 * width / steps
    bar_y = height - 0.01 * height - radius if inside else height + 0.04 * height + radius
    label_y = bar_y - radius - 0.07 * height if inside else bar_y + radius
    xs = (np.arange(steps) + 0.5) * width / steps
    colours = colorize((lo + xs / width * (hi - lo))[None, :], lo, hi, colormap)[0]
    bar = rr.Points2D(np.c_[xs, np.full(steps, bar_y)], radii=radius, colors=colours)
    fractions = (0.1, 0.5, 0.9)
    decimals = 3 if unit.strip() == "m" else None
    text = [f"{lo + f * (hi - lo):.{decimals}f}{unit}" if decimals else f"{lo + f * (hi - lo):.3g}{unit}"
            for f in fractions]
    labels = rr.Points2D([[f * width, label_y] for f in fractions], radii=0.01, colors=[(60, 60, 60)],
                         labels=text, show_labels=True)
    return bar, labels


def value_range(values: np.ndarray, valid=None) -> tuple[float, float]:
    """(min, max) of the finite (and ``valid``) values, (0, 1) when there are none; never an empty interval."""
    values = np.asarray(values, dtype=np.float64)
    keep = np.isfinite(values) if valid is None else np.isfinite(values) & valid
    if not keep.any():
        return 0.0, 1.0
    lo, hi = float(values[keep].min()), float(values[keep].max())
    return (lo, hi) if hi > lo else (lo, lo + 1e-3)


def _pixel_centre(row: float, col: float) -> list[float]:
    """Image coordinates (x = column, y = row) of a heightmap cell's centre."""
    return [col + 0.5, row + 0.5]


def world_to_pixel(p_W: np.ndarray, X_W_bin) -> list[float]:
    """Heightmap image coordinates (x = col, y = row, continuous) of a world point."""
    p = np.asarray(p_W, float) - X_W_bin.translation()
    return [(p[1] + A.BIN_INNER_SIZE[1] / 2) / A.RESOLUTION, (p[0] + A.BIN_INNER_SIZE[0] / 2) / A.RESOLUTION]


def _as_numpy(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)
