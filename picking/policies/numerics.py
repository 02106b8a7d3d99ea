"""Small numerical helpers shared by the policies."""

from __future__ import annotations


def bf16_supported() -> bool:
    """True when this CPU runs bf16 matmuls/convs natively (AMX or AVX512-BF16), so autocast pays off."""
    import torch

    try:
        if torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported():
            return bool(torch.backends.mkldnn.is_available())
    except AttributeError:  # older torch without the private probes: stay in fp32
        return False
    return False


def linear_schedule(step: int, start: float, end: float, steps: int) -> float:
    """``start`` at step 0, linearly to ``end`` at ``steps``, then ``end`` (the paper's epsilon)."""
    if steps <= 0:
        return end
    return start + min(max(step, 0) / steps, 1.0) * (end - start)
