"""The D415 adapter (picking.hardware.realsense) against pyrealsense2's software_device, fed with frames our
simulated wrist camera renders: the heightmap built from what the adapter returns equals the simulation's
within 1 mm wherever both have depth."""

from __future__ import annotations

import numpy as np
import pytest

rs = pytest.importorskip("pyrealsense2", exc_type=ImportError)  # the hardware extra (also in the test extra)


from picking.hardware.realsense import SoftwareDevice as SoftwareD415  # noqa: E402  (after the importorskip)


def test_the_d415_adapter_gives_the_simulated_heightmap(make_env):
    from picking.hardware.config import HardwareConfig
    from picking.hardware.realsense import RealSenseCamera
    from picking.perception import make_observation

    env = make_env("scenes/cube_center.yaml")
    sim_obs, _ = env.reset(0)
    raw = env.station.capture()
    scenario = env.scenario
    hw_scenario = type(scenario)(**{**scenario.__dict__, "hardware": HardwareConfig(lcm_url="memq://")})
    device = SoftwareD415(env.intrinsics)
    camera = RealSenseCamera(hw_scenario, source=device)
    # Read back from the device's stream profile (librealsense keeps float32).
    k, k_sim = camera.intrinsics, env.intrinsics
    assert (k.width, k.height) == (k_sim.width, k_sim.height)
    np.testing.assert_allclose([k.fx, k.fy, k.cx, k.cy], [k_sim.fx, k_sim.fy, k_sim.cx, k_sim.cy], rtol=1e-6)
    device.show(raw["rgb"], raw["depth"])
    frame = camera.capture()
    assert frame["depth"].dtype == np.float32 and frame["rgb"].shape == raw["rgb"].shape
    hw_obs = make_observation({**frame, "X_WC": raw["X_WC"]}, camera.intrinsics, env.station.X_W_source_bin,
                              env.reference)
    both = sim_obs.valid & hw_obs.valid
    assert both.mean() > 0.9, f"only {both.mean():.0%} of the cells have depth in both"
    error = np.abs(hw_obs.heightmap[3] - sim_obs.heightmap[3])[both]
    print(f"heightmap: {both.sum()} cells compared, max height error {1e3 * error.max():.2f} mm")
    assert error.max() <= 0.001
    # The object is seen where the simulation sees it.
    assert np.count_nonzero(hw_obs.mask != sim_obs.mask) <= 0.01 * hw_obs.mask.size


def test_the_hardware_station_captures_through_the_adapter():
    """End to end on the hardware station: the camera pose from the measured joints and the scene's
    extrinsic, the images from the adapter; the heightmap equals the one the robot side's renderer gives."""
    from pydrake.lcm import DrakeLcm

    from picking.hardware.config import HardwareConfig
    from picking.hardware.realsense import RealSenseCamera
    from picking.hardware.robot_side import LcmRobotStation, RobotClock
    from picking.hardware.station import HardwareStation
    from picking.perception import Intrinsics, make_observation
    from picking.scenario import load_scenario

    scenario = load_scenario("scenes/cube_center.yaml")
    scenario.hardware = HardwareConfig(lcm_url="memq://", confirm_first_motion=False)
    lcm = DrakeLcm("memq://")
    robot = LcmRobotStation(scenario, lcm)
    robot.reset(0)
    k = Intrinsics.from_depth_camera(robot.depth_camera)
    device = SoftwareD415(k)
    station = HardwareStation(scenario, lcm=lcm, clock=RobotClock(robot),
                              camera=RealSenseCamera(scenario, source=device))
    truth = robot.capture()
    device.show(truth["rgb"], truth["depth"])
    frame = station.capture()
    np.testing.assert_allclose(frame["X_WC"].GetAsMatrix4(), truth["X_WC"].GetAsMatrix4(), atol=1e-9)
    assert np.isclose(station.intrinsics().fx, k.fx)  # the device's, through the station
    X_W_bin = station.X_W_source_bin
    a = make_observation(truth, k, X_W_bin, None)
    b = make_observation(frame, station.intrinsics(), X_W_bin, None)
    both = a.valid & b.valid
    assert both.mean() > 0.9
    assert np.abs(a.heightmap[3] - b.heightmap[3])[both].max() <= 0.001


def _hardware_scenario(scenario, **camera):
    import dataclasses

    from picking.hardware.config import HardwareConfig, RealSense

    return dataclasses.replace(scenario, hardware=HardwareConfig(lcm_url="memq://", camera=RealSense(**camera)))


def test_recorded_frames_replay_into_the_same_heightmap(make_env, tmp_path):
    """run --record-camera keeps the frames the adapter captured; hardware.camera.replay plays them back
    through the same adapter (alignment, post-filters), and the heightmap is the same."""
    from picking.hardware.realsense import RealSenseCamera
    from picking.perception import make_observation

    env = make_env("scenes/cube_center.yaml")
    env.reset(0)
    raw = env.station.capture()
    device = SoftwareD415(env.intrinsics)
    path = tmp_path / "frames"
    live = RealSenseCamera(_hardware_scenario(env.scenario, filters=["hole_filling"]), source=device, record_to=path)
    device.show(raw["rgb"], raw["depth"])
    first = live.capture()
    device.show(raw["rgb"][::-1].copy(), raw["depth"][::-1].copy())  # a second, different frame
    second = live.capture()
    replay = RealSenseCamera(_hardware_scenario(env.scenario, filters=["hole_filling"], replay=str(path)))
    replayed = [replay.capture() for _ in range(2)]
    for captured, again in zip((first, second), replayed):
        np.testing.assert_array_equal(again["rgb"], captured["rgb"])
        np.testing.assert_array_equal(again["depth"], captured["depth"])

    def heightmap(frame, camera):
        return make_observation({**frame, "X_WC": raw["X_WC"]}, camera.intrinsics, env.station.X_W_source_bin,
                                env.reference).heightmap

    np.testing.assert_array_equal(heightmap(replayed[0], replay), heightmap(first, live))
    with pytest.raises(RuntimeError, match="all 2 recorded frames played"):
        replay.capture()
    assert sorted(f.name for f in path.iterdir()) == ["frame_00000.npz", "frame_00001.npz", "meta.npz"]
    with pytest.raises(RuntimeError, match="not an empty folder"):  # a recording is never written over
        RealSenseCamera(_hardware_scenario(env.scenario), source=device, record_to=path)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "meta.npz").write_bytes(b"not frames")
    with pytest.raises(RuntimeError, match="not a camera recording"):
        RealSenseCamera(_hardware_scenario(env.scenario, replay=str(tmp_path / "junk")))


def test_post_filters_run_on_the_aligned_depth(make_env):
    from picking.hardware.realsense import RealSenseCamera

    env = make_env("scenes/cube_center.yaml")
    env.reset(0)
    raw = env.station.capture()
    depth = raw["depth"].copy()
    depth[100:104, 200:204] = np.nan  # a hole the hole-filling filter closes
    device = SoftwareD415(env.intrinsics)
    camera = RealSenseCamera(_hardware_scenario(env.scenario, filters=["spatial", "temporal", "hole_filling"]),
                             source=device)
    device.show(raw["rgb"], depth)
    frame = camera.capture()
    assert frame["depth"].shape == depth.shape and np.all(frame["depth"][100:104, 200:204] > 0)
