"""The wrist D415 through pyrealsense2: the hardware station's ``camera.*`` ports.

A pipeline at the scene's mode (``camera.width`` x ``camera.height``, ``hardware.camera.fps``; depth z16,
colour rgb8), depth aligned to colour (``rs.align``), so one pinhole serves both images: the colour
stream's intrinsics as the device reports them (their lens distortion is not modelled; the D415's colour
coefficients are near zero). Depth is scaled by the device's depth units into metres, 0 where there is no
depth. The camera pose is not the camera's business: the station computes it from the measured joints and
the scene's hand-eye extrinsic (``camera.extrinsic``), as the simulation does.

``source`` is anything with ``wait_for_frames(timeout_ms)``, ``depth_scale`` and ``color_intrinsics``: a
:class:`DevicePipeline` on the cell, a software device in the tests (``tests/test_realsense.py``).
"""

from __future__ import annotations

import numpy as np

from picking.perception import Intrinsics
from picking.scenario import Scenario


def import_pyrealsense2():
    """pyrealsense2, or an ImportError that says what is missing: its wheel loads the system's libusb-1.0
    (Debian: ``apt-get install libusb-1.0-0``), which a fresh machine may not have."""
    try:
        import pyrealsense2
    except ModuleNotFoundError as e:
        raise ImportError("the D415 needs pyrealsense2: pip install -e '.[hardware]'") from e
    except ImportError as e:  # the wheel is there, a shared library it links is not
        raise ImportError(f"pyrealsense2 cannot load ({e}); on Debian/Ubuntu: apt-get install libusb-1.0-0") from e
    return pyrealsense2


class DevicePipeline:
    """A started ``rs.pipeline`` on the scene's D415 (by serial, or the only one connected)."""

    def __init__(self, scenario: Scenario):
        rs = import_pyrealsense2()

        cam, hw = scenario.camera, scenario.hardware.camera
        config = rs.config()
        if hw.serial:
            config.enable_device(hw.serial)
        config.enable_stream(rs.stream.depth, cam.width, cam.height, rs.format.z16, hw.fps)
        config.enable_stream(rs.stream.color, cam.width, cam.height, rs.format.rgb8, hw.fps)
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(config)
        except RuntimeError as e:
            raise RuntimeError(f"{scenario.source}: cannot start the D415 {hw.serial or '(any)'} at "
                               f"{cam.width}x{cam.height} {hw.fps} fps: {e}") from None
        self.depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()
        self.color_intrinsics = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()

    def wait_for_frames(self, timeout_ms: int):
        return self.pipeline.wait_for_frames(timeout_ms)

    def stop(self) -> None:
        self.pipeline.stop()


class RealSenseCamera:
    """``capture()`` -> ``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float32 metres, aligned to colour."""

    def __init__(self, scenario: Scenario, source=None):
        rs = import_pyrealsense2()

        self.scenario = scenario
        self.timeout_ms = int(1000 * scenario.hardware.camera.timeout)
        self.source = source if source is not None else DevicePipeline(scenario)
        self._align = rs.align(rs.stream.color)
        k = self.source.color_intrinsics
        self.intrinsics = Intrinsics(k.width, k.height, k.fx, k.fy, k.ppx, k.ppy)
        if (k.width, k.height) != (scenario.camera.width, scenario.camera.height):
            raise RuntimeError(f"{scenario.source}: the camera streams {k.width}x{k.height}, the scene asks for "
                               f"{scenario.camera.width}x{scenario.camera.height}")
        for _ in range(scenario.hardware.camera.warmup_frames if source is None else 0):
            self.source.wait_for_frames(self.timeout_ms)  # auto-exposure settles

    def capture(self) -> dict:
        frames = self._align.process(self.source.wait_for_frames(self.timeout_ms))
        depth, color = frames.get_depth_frame(), frames.get_color_frame()
        if not depth or not color:
            raise RuntimeError("the D415 delivered a frame set without depth or colour")
        z = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(self.source.depth_scale)
        return {"rgb": np.array(np.asanyarray(color.get_data())[:, :, :3], copy=True), "depth": z}
