"""Small helpers shared by the policies."""

from __future__ import annotations

import dataclasses
import os
from typing import Any


def bf16_supported() -> bool:
    """True when this CPU runs bf16 matmuls/convs natively (AMX or AVX512-BF16), so autocast pays off.
    ``PICKING_BF16=off`` in the environment says False anywhere: fp32 as on a CPU without them (the networks
    issue's speed targets are fp32; the same seeds then can give other episodes, README)."""
    import torch

    if os.environ.get("PICKING_BF16", "").lower() in ("off", "0", "false"):
        return False
    try:
        if torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported():
            return bool(torch.backends.mkldnn.is_available())
    except AttributeError:  # older torch without the private probes: stay in fp32
        return False
    return False


def adam(params, lr: float, weight_decay: float = 0.0):
    """Adam, fused where this torch build supports it for the device (~3.5x faster step on CPU)."""
    import torch

    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)


def linear_schedule(step: int, start: float, end: float, steps: int) -> float:
    """``start`` at step 0, linearly to ``end`` at ``steps``, then ``end`` (the paper's epsilon)."""
    if steps <= 0:
        return end
    return start + min(max(step, 0) / steps, 1.0) * (end - start)


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """A policy config dataclass from a saved dict; unknown fields (a file from other code) are an error."""
    unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields: {sorted(unknown)}")
    return cls(**dict(data))
