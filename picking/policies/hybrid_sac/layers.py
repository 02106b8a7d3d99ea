"""The layers of the hybrid SAC networks (:mod:`.model`): the Pixel Encoder (residual convolutions), the
pointwise heads that run as 1x1 convolutions on maps or as Linear layers on gathered pixels, and the CPU
kernels they choose between (oneDNN's prepacked convolutions and fused linear, where this CPU has them)."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn
from torch.utils._python_dispatch import _get_current_dispatch_mode

EMBEDDING_CHANNELS = 64
HEIGHTMAP_CHANNELS = 4  # R, G, B in [0, 1], height above the table in m


@functools.cache
def onednn_bf16() -> bool:
    """Whether oneDNN has bf16 kernels on this CPU (AVX-512 or AVX-NE-CONVERT). Without them (e.g. an AVX2-only
    CPU) its bf16 weight reorder and fused linear raise, and bf16 tensors take aten's kernels instead."""
    if not torch.backends.mkldnn.is_available():
        return False
    probe = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
    return bool(probe()) if probe is not None else False


ConvRunner = Callable[[nn.Conv2d, torch.Tensor, bool], torch.Tensor]  # (layer, input, then ReLU?) -> output


def run_conv(layer: nn.Conv2d, x: torch.Tensor, relu: bool) -> torch.Tensor:
    """The layer, then a ReLU if ``relu``."""
    y = layer(x)
    return F.relu(y, inplace=True) if relu else y


class PrepackedConvs:
    """A :data:`ConvRunner` for inference on oneDNN (bf16 where the CPU has its kernels, or fp32): each
    layer's weight reordered once into oneDNN's own layout (per input shape), and ReLU fused into the
    convolution.

    PyTorch reorders a convolution's weight on every call; at batch 1 that is up to half of a layer's time
    (bf16: 0.28 -> 0.14 ms for the 256 -> 512 grouped layer at 15 x 20; fp32 on a 2-core AVX2 EPYC: both
    encoders 30.9 -> 25.8 ms). The same numbers bit for bit (measured; in bf16 the fused ReLU acts before
    the one rounding, which keeps signs). The layers' weights must not change afterwards: build a new one
    with the layers (see :meth:`HybridPolicyNetworks.embeddings`).
    """

    def __init__(self):
        self._packed: dict[tuple, torch.Tensor] = {}

    @staticmethod
    def available(x: torch.Tensor, weight: torch.Tensor) -> bool:
        precision = x.dtype == weight.dtype and (x.dtype == torch.float32 or (x.dtype == torch.bfloat16 and onednn_bf16()))
        # under a dispatch mode (the FLOP counter of bench_policy.py, tracing) PyTorch's own convolution, which
        # such modes see; the packed kernels are opaque to them
        return (not torch.is_grad_enabled() and x.device.type == "cpu" and precision
                and _get_current_dispatch_mode() is None
                and torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_reorder_convolution_weight")
                and hasattr(torch.ops.mkldnn, "_convolution_pointwise")
                and x.is_contiguous(memory_format=torch.channels_last))

    def __call__(self, layer: nn.Conv2d, x: torch.Tensor, relu: bool) -> torch.Tensor:
        geometry = (list(layer.padding), list(layer.stride), list(layer.dilation), layer.groups)
        key = (id(layer), tuple(x.shape), relu)
        if key not in self._packed:
            # The first call per layer and shape checks the packed kernel against PyTorch's own: oneDNN may
            # choose another algorithm for packed weights (measured: one 1x1 layer of 14, 5e-8 apart in fp32
            # on an AVX2 EPYC). Such a layer keeps PyTorch's path, so the numbers stay the same bit for bit.
            packed = torch.ops.mkldnn._reorder_convolution_weight(layer.weight, *geometry, list(x.shape))
            plain = run_conv(layer, x, relu)
            fused = torch.ops.mkldnn._convolution_pointwise(x, packed, layer.bias, *geometry,
                                                            "relu" if relu else "none", [], "")
            self._packed[key] = packed if torch.equal(fused, plain) else None
            return plain
        packed = self._packed[key]
        if packed is None:
            return run_conv(layer, x, relu)
        return torch.ops.mkldnn._convolution_pointwise(x, packed, layer.bias, *geometry,
                                                       "relu" if relu else "none", [], "")


class ResBlock(nn.Module):
    """RB(c): two 3x3 convolutions with ReLU and a residual connection (1x1 projection if channels change).

    ``groups`` > 1: that many independent blocks side by side, as grouped convolutions (channels x groups).
    """

    def __init__(self, in_channels: int, out_channels: int, groups: int = 1):
        super().__init__()
        i, o, g = in_channels * groups, out_channels * groups, groups
        self.conv1 = nn.Conv2d(i, o, 3, padding=1, groups=g)
        self.conv2 = nn.Conv2d(o, o, 3, padding=1, groups=g)
        self.proj = nn.Conv2d(i, o, 1, groups=g) if in_channels != out_channels else nn.Identity()

    def forward(self, x: torch.Tensor, conv: ConvRunner | None = None) -> torch.Tensor:
        conv = conv or run_conv
        skip = x if isinstance(self.proj, nn.Identity) else conv(self.proj, x, False)
        return F.relu(conv(self.conv2, conv(self.conv1, x, True), False) + skip, inplace=True)


class PixelEncoder(nn.Module):
    """C(3,64)-MP-RB(128)-MP-RB(256)-RB(128)-UP-RB(64)-UP-C(64); output has the input's H x W exactly.
    (The paper's widths; ``width`` scales them all: C(3,w)-MP-RB(2w)-MP-RB(4w)-RB(2w)-UP-RB(w)-UP-C(out).)

    C(3,64) is a 3x3 conv with 64 channels; MP a 3x3 max-pool with stride 2 and padding 1 (60x80 -> 30x40
    -> 15x20); UP a bilinear upsampling to the size of the matching encoder level (x2 for 60x80); the final
    C(64) is a 3x3 conv without activation.
    """

    def __init__(self, in_channels: int = HEIGHTMAP_CHANNELS, out_channels: int = EMBEDDING_CHANNELS,
                 copies: int = 1, width: int = 64):
        super().__init__()
        n = copies  # see stacked(): n encoders of one input side by side, their channels concatenated
        w = self.width = int(width)  # the paper's 64; levels w, 2w, 4w, 2w, w (FLOPs scale with w^2)
        self.conv_in = nn.Conv2d(in_channels, w * n, 3, padding=1)
        self.pool = nn.MaxPool2d(3, stride=2, padding=1)
        self.rb1 = ResBlock(w, 2 * w, n)
        self.rb2 = ResBlock(2 * w, 4 * w, n)
        self.rb3 = ResBlock(4 * w, 2 * w, n)
        self.rb4 = ResBlock(2 * w, w, n)
        self.conv_out = nn.Conv2d(w * n, out_channels * n, 3, padding=1, groups=n)

    @classmethod
    def stacked(cls, encoders: list[PixelEncoder]) -> PixelEncoder:
        """One inference-only encoder computing all of ``encoders`` on the same input: (B, 4, H, W) ->
        (B, n * 64, H, W), encoder i's embedding in channels [64 i, 64 (i+1)).

        Grouped convolutions, so every kernel does n encoders' work: at batch 1 on 2 cores the two
        primitives' encoders take 5.0 ms this way against 6.2-6.9 ms one after the other, with the same
        numbers (bf16, channels_last: bit for bit, measured). Weights are copies: build again after an update.
        """
        first = encoders[0]
        weight = first.conv_in.weight
        out = cls(first.conv_in.in_channels, first.conv_out.out_channels, copies=len(encoders), width=first.width)
        out = out.to(dtype=weight.dtype, device=weight.device).requires_grad_(False).eval()
        if weight.is_contiguous(memory_format=torch.channels_last):
            out = out.to(memory_format=torch.channels_last)
        with torch.no_grad():
            for name, target in out.named_parameters():
                source = torch.cat([e.get_parameter(name) for e in encoders], 0)
                target.copy_(source)
        return out

    def forward(self, x: torch.Tensor, conv: ConvRunner | None = None) -> torch.Tensor:
        """``conv``: runs each convolution (:func:`run_conv`, or :class:`PrepackedConvs` for inference)."""
        conv = conv or run_conv
        size0 = x.shape[-2:]
        x = conv(self.conv_in, x, True)
        x = self.rb1(self.pool(x), conv)
        size1 = x.shape[-2:]
        x = self.rb3(self.rb2(self.pool(x), conv), conv)
        x = F.interpolate(x, size=size1, mode="bilinear", align_corners=False)
        x = self.rb4(x, conv)
        x = F.interpolate(x, size=size0, mode="bilinear", align_corners=False)
        return conv(self.conv_out, x, False)


def _fused_linear_relu(x: torch.Tensor, weight: torch.Tensor) -> bool:
    """Whether to run linear + ReLU as one oneDNN kernel: bf16 inference on a CPU build with oneDNN.

    Same numbers as the two separate ops (the ReLU acts on the fp32 accumulator before the one rounding to
    bf16, and rounding keeps signs), ~1.6x faster for 4,800 pixels. Never with autograd or autocast.
    """
    return (not torch.is_grad_enabled() and x.device.type == "cpu" and x.dtype == torch.bfloat16
            and weight.dtype == torch.bfloat16 and hasattr(torch.ops.mkldnn, "_linear_pointwise")
            and onednn_bf16())


class PointwiseMLP(nn.Module):
    """A stack of 1x1 convolutions with ReLU between them, usable on maps or on (N, C) pixel vectors."""

    def __init__(self, channels: tuple[int, ...]):
        super().__init__()
        self.layers = nn.ModuleList(nn.Conv2d(a, b, 1) for a, b in itertools.pairwise(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, C_out, H, W), run as Linear layers on the (B*H*W, C) pixel vectors.

        For a channels_last map the permute/reshape is free and the matmuls are ~1.7x faster than 1x1 convs.
        """
        b, c, h, w = x.shape
        out = self.forward_points(x.permute(0, 2, 3, 1).reshape(b * h * w, c))
        return out.reshape(b, h, w, -1).permute(0, 3, 1, 2)

    def forward_points(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """(N, C) -> (N, C_out) with the same weights as Linear layers.

        ``detach_params`` keeps gradients from flowing into this module's weights (used by the actor loss,
        which must not train the critic) while still flowing into ``x``.
        """
        fuse = _fused_linear_relu(x, self.layers[0].weight)
        for i, layer in enumerate(self.layers):
            w = layer.weight.flatten(1)
            b = layer.bias
            if detach_params:
                w, b = w.detach(), b.detach()
            if fuse:  # the last layer too: oneDNN's kernel is ~5x aten's bf16 addmm for a few outputs
                x = torch.ops.mkldnn._linear_pointwise(x, w, b, "none" if i + 1 == len(self.layers) else "relu", [], "")
            elif i + 1 == len(self.layers):
                x = F.linear(x, w, b)
            else:
                x = F.relu(F.linear(x, w, b), inplace=True)  # safe: linear's backward does not need its output
        return x
