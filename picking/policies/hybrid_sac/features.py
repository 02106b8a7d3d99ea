"""Fixed (weight-free) inputs of the critic (ours): the height's local orientation at every cell, and the
sampling pattern of the steered critic laid out in the gripper's frame."""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from torch import nn

ORIENTATION_CHANNELS = 3  # (cos 2 phi, sin 2 phi) of the local height gradient, and its strength
ORIENTATION_SIGMA = 2.0  # cells: the structure tensor's averaging window (a 2.5 cm rod is 5 cells wide)
ORIENTATION_FLOOR = 0.002 ** 2  # (m per cell)^2: gradients below ~2 mm per cell (sensor noise) count as flat


class OrientationFeatures(nn.Module):
    """The local orientation of the height channel (ours), as a structure tensor: per cell the doubled angle
    (cos 2 phi, sin 2 phi) of the dominant height gradient phi (across an elongated object's long axis) and
    its strength in [0, 1) (0 on flat floor). The same doubled-angle form as the periodic yaw code, so the
    critic's product fusion can compare the closing axis with the object's axis at once. Fixed kernels, no
    weights; computed after rotation augmentation, so it turns with the scene."""

    def __init__(self):
        super().__init__()
        sobel = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]]) / 8.0
        self.register_buffer("d_col", sobel.view(1, 1, 3, 3), persistent=False)  # d/d(col) = d/dy
        self.register_buffer("d_row", sobel.t().contiguous().view(1, 1, 3, 3), persistent=False)  # d/dx
        r = int(math.ceil(2.5 * ORIENTATION_SIGMA))
        g = torch.exp(-0.5 * (torch.arange(-r, r + 1, dtype=torch.float32) / ORIENTATION_SIGMA) ** 2)
        g = g / g.sum()
        self.register_buffer("smooth", (g[:, None] * g[None, :]).view(1, 1, 2 * r + 1, 2 * r + 1), persistent=False)

    def forward(self, height: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) heights in m -> (B, 3, H, W) float32 (also under autocast: squared gradients of
        millimetres are below bf16's resolution)."""
        with torch.autocast(device_type=height.device.type, enabled=False):
            return self._features(height.float())

    def _features(self, height: torch.Tensor) -> torch.Tensor:
        h = F.pad(height, (1, 1, 1, 1), mode="replicate")
        gx, gy = F.conv2d(h, self.d_row), F.conv2d(h, self.d_col)
        r = self.smooth.shape[-1] // 2
        tensor = F.conv2d(F.pad(torch.cat([gx * gx, gy * gy, gx * gy], 1).view(-1, 1, *gx.shape[-2:]),
                                (r, r, r, r), mode="replicate"), self.smooth).view(gx.shape[0], 3, *gx.shape[-2:])
        jxx, jyy, jxy = tensor.unbind(1)
        energy = jxx + jyy + ORIENTATION_FLOOR
        return torch.stack([(jxx - jyy) / energy, 2.0 * jxy / energy, 1.0 - ORIENTATION_FLOOR / energy], dim=1)


STEERED_ACROSS = tuple(range(-8, 9, 2))  # cells along the fingers' closing axis (+-4 cm: where they land)


def steered_along(reach: int) -> tuple[int, ...]:
    """Cells along the hand's long axis: every second cell within +-reach (a finger is ~2 cm wide)."""
    return tuple(range(-reach, reach + 1, 2))


def steered_offsets(yaw: torch.Tensor, along: tuple[int, ...] = steered_along(2)) -> torch.Tensor:
    """(N,) yaws -> (N, P, 2) (row, col) offsets in cells of the sampling points in the gripper's frame.

    Conventions of :mod:`picking.action_space` ((row, col) = (x, y)): at pitch 0 the fingers close along
    tool y = (sin yaw, -cos yaw) and the hand's long axis is tool x = (cos yaw, sin yaw). The pattern is
    symmetric under the hand's half turn, so the sampled set does not jump at the yaw wrap.
    """
    u, v = _pattern(tuple(along), yaw.device)
    cos, sin = torch.cos(yaw.float())[:, None], torch.sin(yaw.float())[:, None]
    return torch.stack([u * sin + v * cos, -u * cos + v * sin], dim=-1)


@functools.lru_cache(maxsize=8)
def _pattern(along: tuple[int, ...], device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """(1, P) cells across and along the hand of the sampling points (built once: read-only)."""
    across = torch.tensor(STEERED_ACROSS, dtype=torch.float32, device=device)
    u, v = torch.meshgrid(across, torch.tensor(along, dtype=torch.float32, device=device), indexing="ij")
    return u.reshape(1, -1), v.reshape(1, -1)
