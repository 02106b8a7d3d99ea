"""Fully convolutional networks of the Berscheid et al. baseline: one output channel per discrete class.

:class:`ClassFCN` maps a heightmap (B, 4, H, W) (R, G, B in [0, 1], height in m) onto raw scores
(B, K, H, W): a small U-Net (two 3x3 convolutions per level, levels at 1, 1/2 and 1/4 resolution,
skip connections, bilinear upsampling back to exactly H x W) and a 1x1 head. Its receptive field is
about 40 cells (20 cm), more than the widest grasp (8 cm). Berscheid et al. apply a network trained on
image windows fully convolutionally with the rotations as input transforms; here the rotations and
widths (or push directions) are output channels instead, which is the same action space in one pass.

* grasp network: K = yaw bins x widths logits, ``sigmoid`` = probability that the grasp succeeds;
* shift network: K = directions, ``tanh`` = predicted change of the nearby max grasp probability.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .configuration import BerscheidConfig

HEIGHTMAP_CHANNELS = 4


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1), nn.ReLU(inplace=True))


class ClassFCN(nn.Module):
    def __init__(self, out_channels: int, config: BerscheidConfig | None = None):
        super().__init__()
        config = config or BerscheidConfig()
        self.use_color = bool(config.use_color)
        mean = torch.tensor([config.rgb_mean] * 3 + [config.height_offset], dtype=torch.float32)
        std = torch.tensor([config.rgb_std] * 3 + [config.height_scale], dtype=torch.float32)
        self.register_buffer("input_mean", mean.view(1, 4, 1, 1), persistent=False)
        self.register_buffer("input_std", std.view(1, 4, 1, 1), persistent=False)
        c1, c2, c3 = config.channels
        cin = HEIGHTMAP_CHANNELS if self.use_color else 1
        self.enc1 = _block(cin, c1)
        self.enc2 = _block(c1, c2)
        self.enc3 = _block(c2, c3)
        self.dec2 = _block(c3 + c2, c2)
        self.dec1 = _block(c2 + c1, c1)
        self.head = nn.Conv2d(c1, int(out_channels), 1)
        self.out_channels = int(out_channels)

    def forward(self, heightmap: torch.Tensor) -> torch.Tensor:
        """(B, 4, H, W) heightmap -> raw scores (B, K, H, W)."""
        x = (heightmap - self.input_mean) / self.input_std
        if not self.use_color:
            x = x[:, 3:4]
        e1 = self.enc1(x)
        e2 = self.enc2(F.max_pool2d(e1, 2, ceil_mode=True))
        e3 = self.enc3(F.max_pool2d(e2, 2, ceil_mode=True))
        d2 = F.interpolate(e3, size=e2.shape[-2:], mode="bilinear", align_corners=False)
        d2 = self.dec2(torch.cat([d2, e2], dim=1))
        d1 = F.interpolate(d2, size=e1.shape[-2:], mode="bilinear", align_corners=False)
        d1 = self.dec1(torch.cat([d1, e1], dim=1))
        return self.head(d1)


class BerscheidNetworks(nn.Module):
    """The grasp network (success logits) and the shift network (grasp-improvement scores)."""

    def __init__(self, config: BerscheidConfig | None = None):
        super().__init__()
        self.config = config or BerscheidConfig()
        self.grasp = ClassFCN(self.config.grasp_classes, self.config)
        self.shift = ClassFCN(self.config.shift_classes, self.config)

    def grasp_probability(self, heightmap: torch.Tensor) -> torch.Tensor:
        """(B, yaw_bins * widths, H, W) success probabilities, float32."""
        return torch.sigmoid(self.grasp(heightmap).float())

    def shift_value(self, heightmap: torch.Tensor) -> torch.Tensor:
        """(B, directions, H, W) predicted change of the max grasp probability near the shift, in [-1, 1]."""
        return torch.tanh(self.shift(heightmap).float())
