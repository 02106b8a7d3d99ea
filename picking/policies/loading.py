"""Opens any policy file written by training and builds the matching policy, told apart by its "format".

Which format belongs to which algorithm, and how its policy is built, is :mod:`picking.policies.registry`
(``load_any_policy``); this module knows no algorithm.

Every policy file is read by :func:`read_checkpoint` (also ``hybrid_sac.load_policy`` and
``berscheid.load_berscheid_policy``): once, with ``torch.load(..., weights_only=True)`` (no arbitrary
pickle), then checked for its format marker, version, required keys and finite weights; building the
networks from it goes through :func:`building`. Every problem raises :class:`PolicyFileError`, one line
that names the file (a ValueError, and a ConfigError that ``picking-cli`` prints); a missing file raises
:class:`PolicyFileMissing`, which is also a FileNotFoundError.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from picking.typed_yaml import ConfigError

PROBLEM_MAX = 300  # characters of a library's message quoted in a PolicyFileError


class PolicyFileError(ConfigError):
    """A policy (or checkpoint) file that cannot be used; one line naming the file and the problem."""


class PolicyFileMissing(PolicyFileError, FileNotFoundError):
    """There is no file at the path given."""


def _one_line(text: str, limit: int = PROBLEM_MAX) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def describe_problem(exc: BaseException) -> str:
    """A short one-line description of what went wrong building networks from a checkpoint."""
    if isinstance(exc, ValueError) and isinstance(exc.__cause__, (KeyError, TypeError, RuntimeError)):
        return describe_problem(exc.__cause__)  # a loader's own wrapper around the actual problem
    if isinstance(exc, KeyError):
        return f"missing entry {exc.args[0]!r}" if exc.args else "a missing entry"
    text = str(exc)
    if isinstance(exc, RuntimeError) and "state_dict" in text:
        # torch's load_state_dict lists every problem on its own line; keep the first ones
        lines = [line.strip() for line in text.splitlines()[1:] if line.strip()]
        text = "; ".join(lines) if lines else text
        return "networks: " + _one_line(text)
    if isinstance(exc, ValueError):
        return _one_line(text)
    return f"{type(exc).__name__}: {_one_line(text)}"


def _non_finite(value: Any, where: str, depth: int = 0) -> str | None:
    """The first place in a checkpoint (a tensor or a float) that holds NaN or infinity."""
    import math

    import numpy as np
    import torch

    if depth > 32:
        return None
    if isinstance(value, torch.Tensor):
        if (value.is_floating_point() or value.is_complex()) and value.numel():
            # in numpy: one small torch op per tensor costs milliseconds on busy cores (thread pool)
            t = value.detach().cpu()
            if t.dtype not in (torch.float16, torch.float32, torch.float64, torch.complex64, torch.complex128):
                t = t.float()  # bfloat16 and friends
            finite = np.isfinite(t.numpy())
            if not finite.all():
                return f"{where} ({int(finite.size - finite.sum())} of {finite.size} values NaN or infinite)"
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else f"{where} ({value})"
    if isinstance(value, dict):
        for k, v in value.items():
            found = _non_finite(v, f"{where}.{k}" if where else str(k), depth + 1)
            if found:
                return found
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            found = _non_finite(v, f"{where}[{i}]", depth + 1)
            if found:
                return found
    return None


def read_checkpoint(path: str | os.PathLike, formats: str | tuple[str, ...],
                    required: tuple[str, ...] = (), max_version: int | None = None,
                    finite: tuple[str, ...] = ("config", "networks", "state")) -> dict[str, Any]:
    """The checkpoint dict in ``path``, checked: format marker in ``formats`` (every algorithm's:
    ``registry.policy_formats()``), version at most
    ``max_version``, every key of ``required`` present, and no NaN or infinity in the entries named by
    ``finite`` (weights and settings; the metadata is free). Raises PolicyFileError naming the file."""
    import torch

    path = Path(path)
    formats = (formats,) if isinstance(formats, str) else tuple(formats)
    if not path.is_file():
        raise PolicyFileMissing(f"{path}: no such policy file")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # not a torch file, truncated, or needs pickle beyond weights_only
        raise PolicyFileError(f"{path}: not a picking policy file (torch.load failed: {type(exc).__name__}: "
                              f"{_one_line(str(exc))})") from None
    expected = " or ".join(repr(f) for f in formats)
    if not isinstance(data, dict):
        raise PolicyFileError(f"{path}: not a picking policy file (a {type(data).__name__}, not a dict; "
                              f"expected format {expected})")
    fmt = data.get("format")
    if fmt not in formats:
        raise PolicyFileError(f"{path}: not a {expected} file (format marker {_one_line(repr(fmt), 80)})")
    try:
        version = int(data.get("version", -1))
    except (TypeError, ValueError):
        raise PolicyFileError(f"{path}: bad {fmt} version {_one_line(repr(data.get('version')), 80)}") from None
    if max_version is not None and version > max_version:
        raise PolicyFileError(f"{path}: {fmt} version {version}; this code reads up to {max_version}")
    missing = [key for key in required if key not in data]
    if missing:
        raise PolicyFileError(f"{path}: not a complete {fmt} file: missing {', '.join(map(repr, missing))}")
    for key in finite:
        if key in data:
            where = _non_finite(data[key], key)
            if where:
                raise PolicyFileError(f"{path}: non-finite values in {where}; refusing to use it")
    return data


@contextlib.contextmanager
def building(path: str | os.PathLike, what: str = "policy") -> Iterator[None]:
    """Turns what building networks from a checkpoint raises (a missing entry, a wrong shape, a bad
    setting) into a one-line PolicyFileError naming ``path``."""
    try:
        yield
    except PolicyFileError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as exc:
        raise PolicyFileError(f"{path}: a {what} file that does not fit this code: "
                              f"{describe_problem(exc)}") from None


def read_checkpoint_version(path: Path, checkpoint: dict[str, Any], max_version: int) -> dict[str, Any]:
    version = int(checkpoint.get("version", -1))
    if version > max_version:
        raise PolicyFileError(f"{path}: {checkpoint['format']} version {version}; this code reads up to "
                              f"{max_version}")
    return checkpoint
