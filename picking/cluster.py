"""Joining an existing Ray cluster with this project's code shipped along, so that the cluster's other nodes
need only Python and the project's dependencies (drake, torch, ray, ...), not a checkout of their own.

The code travels as a Ray runtime environment: from a checkout, its working tree (picking/, cli/, scenes/,
models/; runs, docs, tests and what git ignores stay behind) as the workers' working directory; from an
installed wheel, the ``picking`` package folder, which carries the scenes and model files as package data.
Scene files and policy files outside what travels are sent as their content by the callers
(:func:`picking.evaluation.evaluate`, :class:`picking.training.Trainer`).
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
CHECKOUT = PACKAGE_DIR.parent if (PACKAGE_DIR.parent / "pyproject.toml").is_file() else None
# What a checkout's working tree keeps to itself (runs hold datasets, recordings and checkpoints).
STAYS_BEHIND = [".git", ".ci", "runs", "out", "build", "docs", "tests", "benchmarks", "*.rrd", "*.egg-info",
                "__pycache__", ".venv"]


def runtime_env() -> dict:
    """The runtime environment that ships this project's code to a cluster's workers."""
    if CHECKOUT is not None:
        return {"working_dir": str(CHECKOUT), "excludes": STAYS_BEHIND}
    return {"py_modules": [str(PACKAGE_DIR)]}


def join(address: str) -> None:
    """Connects this process to the Ray cluster at ``address`` (``host:port`` of its head, or ``auto``) with
    the code shipped along. ValueError, in one line, when there is no cluster there."""
    import ray

    if ray.is_initialized():
        return
    _check_reachable(address)
    try:
        ray.init(address=address, runtime_env=runtime_env(), log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise ValueError(f"--ray-address {address}: cannot join a Ray cluster there "
                         f"({' '.join(str(e).split())[:300]})") from None


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A ``host:port`` with no server behind it fails here at once (Ray itself retries for minutes)."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" and the like: Ray finds the cluster itself
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise ValueError(f"--ray-address {address}: cannot join a Ray cluster there (no head node answers: "
                         f"{e.strerror or e})") from None
