"""The wrist D415 through pyrealsense2: the hardware station's ``camera.*`` ports.

A pipeline at the scene's mode (``camera.width`` x ``camera.height``, ``hardware.camera.fps``; depth z16,
colour rgb8), depth aligned to colour (``rs.align``), so one pinhole serves both images: the colour
stream's intrinsics as the device reports them (their lens distortion is not modelled; the D415's colour
coefficients are near zero). Depth is scaled by the device's depth units into metres, 0 where there is no
depth. The camera pose is not the camera's business: the station computes it from the measured joints and
the scene's hand-eye extrinsic (``camera.extrinsic``), as the simulation does.

``source`` is anything with ``wait_for_frames(timeout_ms)``, ``depth_scale`` and ``color_intrinsics``: a
:class:`DevicePipeline` on the cell (with the scene's visual preset and advanced-mode JSON), a
:class:`SoftwareDevice` fed with frames (the tests' rendered ones), or a :class:`Replay` of frames recorded
with ``record_to`` (``picking-cli run --record-camera``), which go through the same alignment and
post-filters (``hardware.camera.filters``) as the device's.
"""

from __future__ import annotations

from pathlib import Path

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
        device = profile.get_device()
        if hw.preset:
            preset = getattr(rs.rs400_visual_preset, hw.preset)
            device.first_depth_sensor().set_option(rs.option.visual_preset, float(int(preset)))
        if hw.advanced_json:
            try:
                text = Path(hw.advanced_json).read_text()
            except OSError as e:
                raise RuntimeError(f"{scenario.source}: field 'hardware.camera.advanced_json': cannot read "
                                   f"{hw.advanced_json} ({e.strerror or e})") from None
            rs.rs400_advanced_mode(device).load_json(text)
        self.depth_scale = device.first_depth_sensor().get_depth_scale()
        depth_stream, color_stream = (profile.get_stream(s).as_video_stream_profile()
                                      for s in (rs.stream.depth, rs.stream.color))
        self.color_intrinsics = color_stream.get_intrinsics()
        self.depth_intrinsics = depth_stream.get_intrinsics()
        extrinsics = depth_stream.get_extrinsics_to(color_stream)
        self.depth_to_color = (list(extrinsics.rotation), list(extrinsics.translation))

    def wait_for_frames(self, timeout_ms: int):
        return self.pipeline.wait_for_frames(timeout_ms)

    def stop(self) -> None:
        self.pipeline.stop()


class RealSenseCamera:
    """``capture()`` -> ``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float32 metres, aligned to colour."""

    def __init__(self, scenario: Scenario, source=None, record_to: str | Path | None = None):
        rs = import_pyrealsense2()

        self.scenario = scenario
        hw = scenario.hardware.camera
        self.timeout_ms = int(1000 * hw.timeout)
        if source is None:
            source = Replay(hw.replay) if hw.replay else DevicePipeline(scenario)
        self.source = source
        self._align = rs.align(rs.stream.color)
        self._filters = [{"spatial": rs.spatial_filter, "temporal": rs.temporal_filter,
                          "hole_filling": rs.hole_filling_filter}[name]() for name in hw.filters]
        self._recorder = FrameRecorder(record_to, self.source) if record_to else None
        k = self.source.color_intrinsics
        self.intrinsics = Intrinsics(k.width, k.height, k.fx, k.fy, k.ppx, k.ppy)
        # the colour lens's five Brown-Conrady coefficients as the device reports them (OpenCV's order), for
        # what undistorts (calibration's board detection); the heightmap's projection does not model them
        coeffs = list(k.coeffs)[:5]
        self.distortion = np.array(coeffs + [0.0] * (5 - len(coeffs)), dtype=float)
        if (k.width, k.height) != (scenario.camera.width, scenario.camera.height):
            raise RuntimeError(f"{scenario.source}: the camera streams {k.width}x{k.height}, the scene asks for "
                               f"{scenario.camera.width}x{scenario.camera.height}")
        for _ in range(hw.warmup_frames if isinstance(source, DevicePipeline) else 0):
            self.source.wait_for_frames(self.timeout_ms)  # auto-exposure settles

    def capture(self) -> dict:
        frames = self.source.wait_for_frames(self.timeout_ms)
        if self._recorder is not None:  # as the device sent them: a replay aligns and filters as configured
            raw_depth, raw_color = frames.get_depth_frame(), frames.get_color_frame()
            if raw_depth and raw_color:
                self._recorder.add(np.asanyarray(raw_color.get_data()), np.asanyarray(raw_depth.get_data()))
        frames = self._align.process(frames)
        depth, color = frames.get_depth_frame(), frames.get_color_frame()
        if not depth or not color:
            raise RuntimeError("the D415 delivered a frame set without depth or colour")
        rgb = np.array(np.asanyarray(color.get_data())[:, :, :3], copy=True)
        for f in self._filters:
            depth = f.process(depth)
        z = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(self.source.depth_scale)
        return {"rgb": rgb, "depth": z}


class SoftwareDevice:
    """A pyrealsense2 software device with a colour (rgb8) stream of the pinhole ``k``
    (:class:`picking.perception.Intrinsics`) and a depth (z16) stream of ``k_depth`` (default: the same),
    ``depth_to_color`` apart ((rotation 9, translation 3), default: one optical frame); ``show`` sets the
    frame that the next ``wait_for_frames`` delivers. A source for :class:`RealSenseCamera` (replays, tests)."""

    def __init__(self, k, depth_units: float = 0.001, k_depth=None, depth_to_color=None):
        rs = import_pyrealsense2()

        self.rs, self.depth_units = rs, float(depth_units)
        self.device = rs.software_device()
        depth_sensor, color_sensor = self.device.add_sensor("Depth"), self.device.add_sensor("Color")
        self.depth_profile = depth_sensor.add_video_stream(
            self._stream(k if k_depth is None else k_depth, rs.stream.depth, rs.format.z16, 2, 0))
        self.color_profile = color_sensor.add_video_stream(self._stream(k, rs.stream.color, rs.format.rgb8, 3, 1))
        depth_sensor.add_read_only_option(rs.option.depth_units, self.depth_units)
        extrinsics = rs.extrinsics()
        rotation, translation = depth_to_color or ([1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0])
        extrinsics.rotation, extrinsics.translation = [float(v) for v in rotation], [float(v) for v in translation]
        self.depth_profile.register_extrinsics_to(self.color_profile, extrinsics)
        self.depth_to_color = (list(extrinsics.rotation), list(extrinsics.translation))
        self.device.create_matcher(rs.matchers.dlr_c)
        self.syncer = rs.syncer()
        self.sensors = (depth_sensor, color_sensor)
        depth_sensor.open(self.depth_profile)
        color_sensor.open(self.color_profile)
        depth_sensor.start(self.syncer)
        color_sensor.start(self.syncer)
        self.depth_scale = self.device.first_depth_sensor().get_depth_scale()
        self.color_intrinsics = self.color_profile.as_video_stream_profile().get_intrinsics()
        self.depth_intrinsics = self.depth_profile.as_video_stream_profile().get_intrinsics()
        self._n, self._frame, self._keep = 0, None, []

    def _stream(self, k, kind, fmt, bpp, uid):
        rs = self.rs
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid, stream.fmt, stream.bpp = kind, 0, uid, fmt, bpp
        stream.width, stream.height, stream.fps = k.width, k.height, 30
        i = rs.intrinsics()
        i.width, i.height, i.ppx, i.ppy, i.fx, i.fy = k.width, k.height, k.cx, k.cy, k.fx, k.fy
        i.model, i.coeffs = rs.distortion.none, [0.0] * 5
        stream.intrinsics = i
        return stream

    def show(self, rgb: np.ndarray, depth_m: np.ndarray) -> None:
        """The next frame: colour (H, W, 3) uint8 and depth in metres (non-finite: no depth)."""
        z = np.where(np.isfinite(depth_m), np.round(depth_m / self.depth_units), 0).astype(np.uint16)
        self.show_z16(rgb, z)

    def show_z16(self, rgb: np.ndarray, z16: np.ndarray) -> None:
        """The next frame with depth in the device's units (z16), as a recording holds it."""
        self._frame = (np.ascontiguousarray(rgb[:, :, :3]), np.ascontiguousarray(z16, dtype=np.uint16))

    def wait_for_frames(self, timeout_ms: int):
        # The syncer may hand out a lone frame before it has matched a pair: deliver until it has a pair.
        for _ in range(10):
            frames = self._deliver(timeout_ms)
            if frames.size() == 2:
                return frames
        return frames

    def _deliver(self, timeout_ms: int):
        rs = self.rs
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


RECORDING_FORMAT = "picking.camera/2"  # a folder: meta.npz and one frame_NNNNN.npz per capture
RECORDING_META = "meta.npz"


def _pinhole(k) -> np.ndarray:
    return np.array([k.width, k.height, k.fx, k.fy, k.ppx, k.ppy], dtype=np.float64)


class FrameRecorder:
    """Keeps every frame set as the device sent it (colour, and depth in the device's units) in the folder
    ``path``: ``meta.npz`` (both streams' pinholes, the depth-to-colour extrinsics, the depth units) once, then
    one ``frame_NNNNN.npz`` per capture, each written atomically, so a capture costs the same however long
    the session ran and a session cut short leaves every frame up to its last capture."""

    def __init__(self, path: str | Path, source):
        from picking import atomic

        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise RuntimeError(f"--record-camera {self.path}: exists and is not an empty folder; give a new one")
        self.path.mkdir(parents=True, exist_ok=True)
        rotation, translation = getattr(source, "depth_to_color", ([1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]))
        atomic.savez(self.path / RECORDING_META, format=np.array(RECORDING_FORMAT),
                     intrinsics=_pinhole(source.color_intrinsics),
                     depth_intrinsics=_pinhole(getattr(source, "depth_intrinsics", source.color_intrinsics)),
                     depth_to_color=np.array([*rotation, *translation], dtype=np.float64),
                     depth_units=np.float64(source.depth_scale))
        self.frames = 0

    def add(self, rgb: np.ndarray, z16: np.ndarray) -> None:
        from picking import atomic

        atomic.savez(self.path / f"frame_{self.frames:05d}.npz", rgb=np.asarray(rgb, dtype=np.uint8),
                     z16=np.asarray(z16, dtype=np.uint16))
        self.frames += 1


class Replay(SoftwareDevice):
    """The frames of a :class:`FrameRecorder` folder, one per ``wait_for_frames``, through a software device
    of the recorded pinhole and depth units; RuntimeError past the last one."""

    def __init__(self, path: str | Path):
        from picking.perception import Intrinsics

        self.path = Path(path)
        try:
            with np.load(self.path / RECORDING_META, allow_pickle=False) as data:  # never unpickle a user's file
                if str(data["format"]) != RECORDING_FORMAT:
                    raise ValueError(f"format {data['format']}, not {RECORDING_FORMAT}")
                k_color, k_depth = (Intrinsics(int(w), int(h), fx, fy, cx, cy)
                                    for w, h, fx, fy, cx, cy in (data["intrinsics"], data["depth_intrinsics"]))
                extrinsics, units = data["depth_to_color"], float(data["depth_units"])
        except (OSError, ValueError, KeyError) as e:
            raise RuntimeError(f"hardware.camera.replay {self.path}: not a camera recording folder of picking-cli "
                               f"run --record-camera ({e})") from None
        self.frames = sorted(self.path.glob("frame_*.npz"))
        super().__init__(k_color, depth_units=units, k_depth=k_depth,
                         depth_to_color=(list(extrinsics[:9]), list(extrinsics[9:])))
        self.next = 0

    def wait_for_frames(self, timeout_ms: int):
        if self.next >= len(self.frames):
            raise RuntimeError(f"hardware.camera.replay {self.path}: all {len(self.frames)} recorded frames played")
        try:
            with np.load(self.frames[self.next], allow_pickle=False) as data:
                rgb, z16 = data["rgb"], data["z16"]
        except (OSError, ValueError, KeyError) as e:
            raise RuntimeError(f"hardware.camera.replay {self.frames[self.next]}: not a recorded frame ({e})") from None
        self.show_z16(rgb, z16)
        self.next += 1
        return super().wait_for_frames(timeout_ms)
