"""Shared fixtures: environments are built once per test module (building takes about a second)."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "2")
# Before anything imports ray: a local Ray listens on 127.0.0.1 only (picking.training.init_local_ray).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
# The reachability map is tested on its own (test_reachability.py); elsewhere a test that changes the cell
# (a camera moved for calibration) must not start a build of minutes.
os.environ.setdefault("PICKING_REACHABILITY", "off")


@pytest.fixture(scope="module")
def make_env():
    """Builds PickingEnv objects on demand and caches them by scene for the module."""
    from picking.env import PickingEnv

    cache = {}

    def make(scene: str, **kwargs):
        key = (scene, tuple(sorted(kwargs.items())))
        if key not in cache:
            cache[key] = PickingEnv(scene, **kwargs)
        return cache[key]

    return make
