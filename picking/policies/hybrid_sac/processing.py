"""Rotation augmentation of replay mini-batches (paper, Method / Training, after Kostrikov et al. 2020).

A sampled transition (s_t, a_t, r_t, s_{t+1}) is replaced by the same transition with the scene rotated by
a random angle theta about the heightmap grid's centre: both heightmaps are rotated, the action's pixel is
moved with them, and its angles are rotated with :func:`picking.action_space.rotate_parameters` (yaw for
both primitives, the push direction for shifts). Conventions are those of :mod:`picking.action_space`:
(row, col) = (x, y), so a rotation by theta about world z is the same rotation in index space,
``p' = c + R(theta) (p - c)`` with ``c = ((H-1)/2, (W-1)/2)`` the grid centre in cell indices.
Cells rotated in from outside the grid get height 0 and colour 0; feasibility masks get False there.

Colour augmentation (ours, :func:`jitter_colors`): the training objects come in two colours and the networks
learned them; on objects of other colours (the unseen set: recoloured to the training colours, the same
networks cleared 90 % of the unseen bin instead of 61 %, docs/learner.md) they shift where they should grasp.
Each sampled transition's colours therefore turn by a random hue, with random saturation and brightness, the
same for s_t and s_{t+1}; the height channel is untouched.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from picking.action_space import ACTION_DIMS, Primitive, denormalize, normalize, rotate_parameters


def _centre(shape: tuple[int, int]) -> tuple[float, float]:
    return (shape[0] - 1) / 2.0, (shape[1] - 1) / 2.0


def rotate_points(points: torch.Tensor, theta: torch.Tensor, shape: tuple[int, int]) -> torch.Tensor:
    """Continuous (row, col) indices (B, ..., 2) rotated by theta (B,) about the grid centre (float64)."""
    points = points.to(torch.float64)
    theta = theta.to(torch.float64).view(-1, *([1] * (points.dim() - 2)))
    cr, cc = _centre(shape)
    dr, dc = points[..., 0] - cr, points[..., 1] - cc
    cos, sin = torch.cos(theta), torch.sin(theta)
    return torch.stack([cr + cos * dr - sin * dc, cc + sin * dr + cos * dc], dim=-1)


def rotate_pixels(pixels: torch.Tensor, theta: torch.Tensor, shape: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Integer pixels (B, 2) after rotating the scene by theta (B,): (rounded pixels (B, 2) long, on-grid (B,))."""
    rotated = torch.round(rotate_points(pixels, theta, shape)).long()
    valid = (rotated[:, 0] >= 0) & (rotated[:, 0] < shape[0]) & (rotated[:, 1] >= 0) & (rotated[:, 1] < shape[1])
    return rotated, valid


def rotation_grid(theta: torch.Tensor, shape: tuple[int, int], dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """``grid_sample`` grid (B, H, W, 2) that rotates images by theta (B,) about the grid centre.

    Output cell p reads the input at c + R(-theta) (p - c); built per axis so non-square grids rotate
    rigidly (``affine_grid``'s normalized coordinates would stretch them).
    """
    h, w = shape
    rows = torch.arange(h, dtype=torch.float64).view(h, 1).expand(h, w)
    cols = torch.arange(w, dtype=torch.float64).view(1, w).expand(h, w)
    out = torch.stack([rows, cols], dim=-1).unsqueeze(0).expand(theta.shape[0], h, w, 2)
    src = rotate_points(out, -theta, shape)  # (B, H, W, 2) source (row, col)
    x = (2.0 * src[..., 1] + 1.0) / w - 1.0  # align_corners=False normalisation
    y = (2.0 * src[..., 0] + 1.0) / h - 1.0
    return torch.stack([x, y], dim=-1).to(dtype)


def rotate_heightmaps(heightmaps: torch.Tensor, theta: torch.Tensor, mode: str = "nearest") -> torch.Tensor:
    """Heightmaps (B, C, H, W) rotated by theta (B,) radians about the grid centre; outside cells -> 0."""
    grid = rotation_grid(theta, tuple(heightmaps.shape[-2:]), torch.float32).to(heightmaps.device)
    out = F.grid_sample(heightmaps.float(), grid, mode=mode, padding_mode="zeros", align_corners=False)
    return out.to(heightmaps.dtype)


def rotate_masks(masks: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
    """Boolean masks (B, K, H, W) rotated by theta (B,) with nearest sampling; outside cells -> False."""
    return rotate_heightmaps(masks.float(), theta, mode="nearest") > 0.5


def rotate_actions(primitives: np.ndarray, params: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Normalized parameters (B, D >= |a|) of each primitive after rotating the scene by theta (B,).

    Goes through physical values: ``normalize(rotate_parameters(denormalize(a), theta))``; columns past a
    primitive's |a| (padding) are returned unchanged.
    """
    params = np.asarray(params, dtype=np.float64)
    out = params.copy()
    for b, (prim, angle) in enumerate(zip(np.asarray(primitives), np.asarray(theta, dtype=np.float64))):
        prim = Primitive(int(prim))
        d = ACTION_DIMS[prim]
        physical = rotate_parameters(prim, denormalize(prim, params[b, :d]), float(angle))
        out[b, :d] = normalize(prim, physical)
    return out


def draw_rotations(
    pixels: torch.Tensor, shape: tuple[int, int], generator: torch.Generator | None = None, tries: int = 8
) -> tuple[torch.Tensor, torch.Tensor]:
    """Random angles in [-pi, pi) (B,) that keep each pixel (B, 2) on the grid, and the rotated pixels.

    Draws ``tries`` candidate angles per sample and keeps the first that leaves the rotated pixel inside
    the grid; a sample with none keeps angle 0 (its pixel is unchanged).
    """
    b = pixels.shape[0]
    candidates = (torch.rand((b, max(int(tries), 1)), generator=generator, dtype=torch.float64) * 2.0 - 1.0) * math.pi
    theta = torch.zeros(b, dtype=torch.float64)
    rotated = pixels.long().clone()
    done = torch.zeros(b, dtype=torch.bool)
    for k in range(candidates.shape[1]):
        new, valid = rotate_pixels(pixels, candidates[:, k], shape)
        take = valid & ~done
        theta[take] = candidates[take, k]
        rotated[take] = new[take]
        done |= take
    return theta, rotated


def hue_matrices(theta: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotations of RGB by theta (B,) radians about the grey axis (1, 1, 1): hue turns, grey stays."""
    k = torch.full((3,), 3.0 ** -0.5, dtype=torch.float64)
    cross = torch.tensor([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]], dtype=torch.float64)
    cos, sin = torch.cos(theta).view(-1, 1, 1), torch.sin(theta).view(-1, 1, 1)
    return cos * torch.eye(3, dtype=torch.float64) + sin * cross + (1.0 - cos) * torch.outer(k, k)


def jitter_colors(batch: dict[str, torch.Tensor], generator: torch.Generator | None = None,
                  saturation: tuple[float, float] = (0.5, 1.5),
                  brightness: tuple[float, float] = (0.75, 1.25)) -> dict[str, torch.Tensor]:
    """A copy of a mini-batch whose colour channels (0-2 of heightmap and next_heightmap, in [0, 1]) are turned
    by a uniform random hue, scaled in saturation (about each cell's grey) and brightness, clipped to [0, 1];
    one draw per transition, applied to both of its heightmaps."""
    b = batch["heightmap"].shape[0]
    draws = torch.rand((b, 3), generator=generator, dtype=torch.float64)
    matrix = hue_matrices((draws[:, 0] * 2.0 - 1.0) * math.pi)
    sat = saturation[0] + draws[:, 1] * (saturation[1] - saturation[0])
    gain = brightness[0] + draws[:, 2] * (brightness[1] - brightness[0])
    grey = torch.full((3, 3), 1.0 / 3.0, dtype=torch.float64)  # each channel -> the mean of the three
    eye = torch.eye(3, dtype=torch.float64)
    # saturation about grey, then hue, then brightness: one linear map per transition
    matrix = gain.view(-1, 1, 1) * (matrix @ (grey + sat.view(-1, 1, 1) * (eye - grey)))
    out = dict(batch)
    for key in ("heightmap", "next_heightmap"):
        x = batch[key]
        rgb = torch.einsum("bij,bjhw->bihw", matrix.to(x.device, torch.float32), x[:, :3].float()).clamp(0.0, 1.0)
        out[key] = torch.cat([rgb.to(x.dtype), x[:, 3:]], dim=1)
    return out


def augment(batch: dict[str, torch.Tensor], generator: torch.Generator | None, config) -> dict[str, torch.Tensor]:
    """The learner's augmentations of a mini-batch as its config asks (``rotation_augmentation``, paper;
    ``color_augmentation``, ours)."""
    if config.rotation_augmentation:
        batch = augment_batch(batch, generator, config.rotation_tries, config.rotation_interpolation)
    if config.color_augmentation:
        batch = jitter_colors(batch, generator)
    return batch


def augment_batch(
    batch: dict[str, torch.Tensor],
    generator: torch.Generator | None = None,
    tries: int = 8,
    mode: str = "nearest",
    theta: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """A rotated copy of a mini-batch: keys heightmap, next_heightmap, pixel, params, primitive (+ next_mask).

    ``theta`` (B,) forces the angles (tests); otherwise they come from :func:`draw_rotations`. Samples whose
    pixel would leave the grid under a forced angle keep angle 0. The angles used are returned under
    ``"rotation"``.
    """
    shape = tuple(batch["heightmap"].shape[-2:])
    pixels = batch["pixel"].long().cpu()
    if theta is None:
        theta, new_pixels = draw_rotations(pixels, shape, generator, tries)
    else:
        theta = torch.as_tensor(theta, dtype=torch.float64).clone()
        new_pixels, valid = rotate_pixels(pixels, theta, shape)
        theta[~valid] = 0.0
        new_pixels[~valid] = pixels[~valid]
    out = dict(batch)
    out["heightmap"] = rotate_heightmaps(batch["heightmap"], theta, mode)
    out["next_heightmap"] = rotate_heightmaps(batch["next_heightmap"], theta, mode)
    if batch.get("next_mask") is not None:
        out["next_mask"] = rotate_masks(batch["next_mask"], theta)
    out["pixel"] = new_pixels.to(batch["pixel"].device)
    params = rotate_actions(batch["primitive"].cpu().numpy(), batch["params"].cpu().numpy(), theta.numpy())
    out["params"] = torch.as_tensor(params, dtype=batch["params"].dtype, device=batch["params"].device)
    out["rotation"] = theta
    return out
