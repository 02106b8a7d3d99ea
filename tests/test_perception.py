"""Perception on known geometry: heightmap heights and cells, and the change-detection mask."""

from __future__ import annotations

import numpy as np

from picking import action_space as A


def _cell_centres():
    rows, cols = np.meshgrid(np.arange(A.HEIGHTMAP_SHAPE[0]), np.arange(A.HEIGHTMAP_SHAPE[1]), indexing="ij")
    return A.pixel_to_xy(rows, cols)


def test_heightmap_of_a_known_box(make_env):
    env = make_env("scenes/cube_center.yaml")
    obs, _ = env.reset(0)
    (cube,) = env.station.active_objects()
    p = env.station.object_pose_in_bin(cube).translation()
    half = 0.02
    x, y = _cell_centres()
    # Cells entirely inside the 4 cm footprint, and cells at least one cell clear of it.
    inside = (np.abs(x - p[0]) < half - A.RESOLUTION / 2) & (np.abs(y - p[1]) < half - A.RESOLUTION / 2)
    outside = (np.abs(x - p[0]) > half + A.RESOLUTION) | (np.abs(y - p[1]) > half + A.RESOLUTION)
    height = obs.heightmap[3]
    assert inside.sum() >= 36
    np.testing.assert_allclose(height[inside], 0.04, atol=0.005)
    assert np.all(height[outside] < 0.005)
    assert obs.heightmap.shape == (4, 60, 80) and obs.heightmap.dtype == np.float32
    # The cube is red: its cells are red in the colour channels.
    assert np.all(obs.heightmap[0][inside] > obs.heightmap[1][inside] + 0.2)


def test_mask_covers_objects_not_floor(make_env):
    env = make_env("random")
    obs, _ = env.reset(5)
    covered = np.zeros(A.HEIGHTMAP_SHAPE, bool)
    x, y = _cell_centres()
    for obj in env.station.active_objects():
        p = env.station.object_pose_in_bin(obj).translation()
        covered |= np.hypot(x - p[0], y - p[1]) < 0.01  # cells near each object's centre
    assert obs.mask[covered].mean() > 0.9
    far = np.ones(A.HEIGHTMAP_SHAPE, bool)
    for obj in env.station.active_objects():
        p = env.station.object_pose_in_bin(obj).translation()
        far &= np.hypot(x - p[0], y - p[1]) > obj.family.half_extent(obj.size) + 0.01
    assert obs.mask[far].mean() < 0.01


def test_empty_bin_has_empty_mask_and_flat_floor(make_env):
    env = make_env("scenes/cube_center.yaml")
    assert np.abs(env.reference[3]).max() < 0.003
    from picking.perception import object_mask

    assert not object_mask(env.reference, env.reference).any()


def test_depth_noise_adds_holes_and_error():
    from picking.perception import add_depth_noise
    from picking.scenario import DepthNoise

    depth = np.full((100, 100), 0.5, np.float32)
    noisy = add_depth_noise(depth, DepthNoise(enabled=True, stddev_at_1m=0.004, hole_fraction=0.05),
                            np.random.default_rng(0))
    holes = noisy == 0
    assert 0.03 < holes.mean() < 0.07
    assert 0.0005 < np.std(noisy[~holes] - 0.5) < 0.0015
    assert add_depth_noise(depth, DepthNoise(enabled=False), np.random.default_rng(0)) is depth
