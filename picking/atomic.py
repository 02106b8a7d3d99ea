"""Atomic file writes: write to a temporary file beside the target, flush it to disk, then rename, so a
reader (or a run killed half-way) never sees a half-written checkpoint, replay memory or report. A write
that fails (a full disk, a folder in the way, no permission) leaves the target as it was and no temporary
file behind."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any


def _temporary(path: Path) -> Path:
    return path.with_name(f"{path.name}.tmp{os.getpid()}")


@contextlib.contextmanager
def _replacing(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """A binary file to write that becomes ``path`` when the block ends without an error."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        with open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _write(path: str | os.PathLike, fill: Callable[[IO[bytes]], Any]) -> None:
    with _replacing(path) as f:
        fill(f)


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    _write(path, lambda f: f.write(data))


def write_text(path: str | os.PathLike, text: str) -> None:
    write_bytes(path, text.encode())


def savez(path: str | os.PathLike, **arrays: Any) -> None:
    """``np.savez`` atomically, under exactly ``path`` (no ".npz" appended; load with allow_pickle=False)."""
    import numpy as np

    _write(path, lambda f: np.savez(f, **arrays))  # a file object stops np.savez from appending ".npz"


def torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save`` atomically (load the result with ``torch.load(..., weights_only=True)``)."""
    import torch

    _write(path, lambda f: torch.save(obj, f))
