"""Atomic file writes: write to a temporary file beside the target, flush it to disk, then rename, so a
reader (or a run killed half-way) never sees a half-written checkpoint, replay memory or report."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def _temporary(path: Path) -> Path:
    return path.with_name(f"{path.name}.tmp{os.getpid()}")


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    tmp = _temporary(path)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_text(path: str | os.PathLike, text: str) -> None:
    write_bytes(path, text.encode())


def savez(path: str | os.PathLike, **arrays: Any) -> None:
    """``np.savez`` atomically, under exactly ``path`` (no ".npz" appended; load with allow_pickle=False)."""
    import numpy as np

    path = Path(path)
    tmp = _temporary(path)
    with open(tmp, "wb") as f:  # a file object stops np.savez from appending ".npz"
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save`` atomically (load the result with ``torch.load(..., weights_only=True)``)."""
    import torch

    path = Path(path)
    tmp = _temporary(path)
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
