"""Opens any policy file written by training and builds the matching policy, told apart by its "format".

* ``"picking.berscheid"`` -> :class:`picking.policies.berscheid.BerscheidPolicy`;
* ``"picking.hybrid_sac"`` -> ``picking.policies.hybrid_sac.policy.HybridSACPolicy.from_checkpoint``.

The file is read once with ``torch.load(..., weights_only=True)`` (no arbitrary pickle); anything else
raises ValueError naming the file.
"""

from __future__ import annotations

import os
from pathlib import Path

BERSCHEID_FORMAT = "picking.berscheid"
HYBRID_SAC_FORMAT = "picking.hybrid_sac"


def load_any_policy(path: str | os.PathLike, env, seed: int = 0):
    """The policy stored in ``path``, acting through ``env.validator`` (feasibility masks)."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such policy file")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # not a torch file, truncated, or needs pickle beyond weights_only
        raise ValueError(f"{path}: not a picking policy file (torch.load failed: {type(exc).__name__}: {exc})") from exc
    fmt = checkpoint.get("format") if isinstance(checkpoint, dict) else None
    try:
        if fmt == BERSCHEID_FORMAT:
            from picking.policies.berscheid import BerscheidPolicy

            return BerscheidPolicy(env.validator, checkpoint, seed)
        if fmt == HYBRID_SAC_FORMAT:
            from picking.policies.hybrid_sac.policy import HybridSACPolicy

            return HybridSACPolicy.from_checkpoint(checkpoint, env.validator, seed)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    found = repr(fmt) if isinstance(checkpoint, dict) else f"a {type(checkpoint).__name__}, not a dict"
    raise ValueError(f"{path}: not a picking policy file (format {found}; expected "
                     f"{BERSCHEID_FORMAT!r} or {HYBRID_SAC_FORMAT!r})")
