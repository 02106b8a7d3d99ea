"""The D415 adapter (picking.hardware.realsense) against pyrealsense2's software_device, fed with frames our
simulated wrist camera renders: the heightmap built from what the adapter returns equals the simulation's
within 1 mm wherever both have depth."""

from __future__ import annotations

import numpy as np
import pytest

rs = pytest.importorskip("pyrealsense2", exc_type=ImportError)  # the hardware extra (also in the test extra)

DEPTH_UNITS = 0.001  # m per z16 step: the D415's default


class SoftwareD415:
    """A software device with a depth (z16) and a colour (rgb8) stream of the simulated camera's pinhole,
    sharing one optical frame (as the simulation's RgbdSensor does); ``show`` sets the frame to deliver."""

    def __init__(self, k):
        self.device = rs.software_device()
        depth_sensor, color_sensor = self.device.add_sensor("Depth"), self.device.add_sensor("Color")
        self.depth_profile = depth_sensor.add_video_stream(self._stream(k, rs.stream.depth, rs.format.z16, 2, 0))
        self.color_profile = color_sensor.add_video_stream(self._stream(k, rs.stream.color, rs.format.rgb8, 3, 1))
        depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS)
        identity = rs.extrinsics()
        identity.rotation, identity.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
        self.depth_profile.register_extrinsics_to(self.color_profile, identity)
        self.device.create_matcher(rs.matchers.dlr_c)
        self.syncer = rs.syncer()
        self.sensors = (depth_sensor, color_sensor)
        depth_sensor.open(self.depth_profile)
        color_sensor.open(self.color_profile)
        depth_sensor.start(self.syncer)
        color_sensor.start(self.syncer)
        self.depth_scale = self.device.first_depth_sensor().get_depth_scale()
        self.color_intrinsics = self.color_profile.as_video_stream_profile().get_intrinsics()
        self._n, self._frame, self._keep = 0, None, []

    @staticmethod
    def _stream(k, kind, fmt, bpp, uid):
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid, stream.fmt, stream.bpp = kind, 0, uid, fmt, bpp
        stream.width, stream.height, stream.fps = k.width, k.height, 30
        i = rs.intrinsics()
        i.width, i.height, i.ppx, i.ppy, i.fx, i.fy = k.width, k.height, k.cx, k.cy, k.fx, k.fy
        i.model, i.coeffs = rs.distortion.none, [0.0] * 5
        stream.intrinsics = i
        return stream

    def show(self, rgb: np.ndarray, depth_m: np.ndarray) -> None:
        z = np.where(np.isfinite(depth_m), np.round(depth_m / DEPTH_UNITS), 0).astype(np.uint16)
        self._frame = (np.ascontiguousarray(rgb[:, :, :3]), z)

    def wait_for_frames(self, timeout_ms: int):
        # The syncer may hand out a lone frame before it has matched a pair: deliver until it has a pair.
        for _ in range(10):
            frames = self._deliver(timeout_ms)
            if frames.size() == 2:
                return frames
        return frames

    def _deliver(self, timeout_ms: int):
        rgb, z = self._frame
        self._n += 1
        self._keep = [rgb, z]  # the device reads the pixels when the frame is dispatched
        for sensor, profile, pixels, bpp in ((self.sensors[0], self.depth_profile, z, 2),
                                             (self.sensors[1], self.color_profile, rgb, 3)):
            frame = rs.software_video_frame()
            frame.pixels, frame.stride, frame.bpp = pixels, pixels.shape[1] * bpp, bpp
            frame.timestamp, frame.frame_number = self._n * 33.3, self._n
            frame.domain, frame.profile = rs.timestamp_domain.hardware_clock, profile.as_video_stream_profile()
            sensor.on_video_frame(frame)
        return self.syncer.wait_for_frames(timeout_ms)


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
