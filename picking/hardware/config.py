"""The scene's ``hardware:`` section: which real cell a scene drives and the limits it must keep.

A scene without it is simulated; with it, ``picking.hardware.make_hardware_station`` talks to the Panda and
the Franka Hand through RobotLocomotion's drake-franka-driver over LCM and to the wrist D415 through
pyrealsense2. Loaded strictly like the rest of the scene (``picking.typed_yaml``): unknown fields, wrong
types and out-of-range values name the file, the field and what is allowed. This module imports nothing
but the loader, so the scene format does not depend on LCM or librealsense being installed.
"""

from __future__ import annotations

import dataclasses

from picking.typed_yaml import ConfigError, spec

PANDA_TORQUE_LIMITS = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]  # N m, Franka's datasheet
D415_FPS = (6, 15, 30, 60, 90)
D415_MODES = ((424, 240), (480, 270), (640, 360), (640, 480), (848, 480), (1280, 720))  # colour and depth


@dataclasses.dataclass
class Channels:
    arm_command: str = spec("PANDA_COMMAND", "lcmt_panda_command to franka_driver (--lcm_command_channel)")
    arm_status: str = spec("PANDA_STATUS", "lcmt_panda_status from franka_driver (--lcm_status_channel)")
    hand_command: str = spec("PANDA_HAND_COMMAND", "lcmt_schunk_wsg_command to franka_hand_driver (mm, N)")
    hand_status: str = spec("PANDA_HAND_STATUS", "lcmt_schunk_wsg_status from franka_hand_driver (mm, N)")

    def validate(self) -> None:
        names = [self.arm_command, self.arm_status, self.hand_command, self.hand_status]
        if any(not n for n in names) or len(set(names)) != len(names):
            raise ConfigError(f"field 'hardware.channels': four distinct, non-empty channel names needed, got {names}")


@dataclasses.dataclass
class Workspace:
    low: list[float] = spec(default_factory=lambda: [-0.25, -0.35, 0.0],
                            doc="lowest x, y, z a commanded TCP may reach, robot base frame, m", low=-1.5, high=1.5, length=3)
    high: list[float] = spec(default_factory=lambda: [0.80, 0.80, 0.95],
                             doc="highest x, y, z a commanded TCP may reach, m", low=-1.5, high=1.5, length=3)

    def validate(self) -> None:
        if any(lo >= hi for lo, hi in zip(self.low, self.high)):
            raise ConfigError(f"field 'hardware.workspace': low {self.low} must be below high {self.high} on every axis")


@dataclasses.dataclass
class RealSense:
    serial: str = spec("", "serial number of the wrist D415 (empty: the only one connected)")
    fps: int = spec(30, "frame rate of the depth and colour streams (the mode's size is camera.width x camera.height)",
                    choices=D415_FPS)
    warmup_frames: int = spec(15, "frames dropped after starting, while auto-exposure settles", low=0, high=300)
    timeout: float = spec(2.0, "longest wait for a frame, s", low=0.1, high=30.0)
    preset: str = spec("", "visual preset of the depth sensor (empty: leave the device's own)",
                       choices=("", "default", "hand", "high_accuracy", "high_density", "medium_density"))
    advanced_json: str = spec("", "an advanced-mode JSON file (exported from the RealSense Viewer) loaded into "
                              "the D415 at start, after the preset (empty: none)")
    filters: list[str] = spec(default_factory=list, doc="post-filters on the depth frame, in this order, after "
                              "aligning it to colour", choices=("spatial", "temporal", "hole_filling"))
    replay: str = spec("", "frames recorded with picking-cli run --record-camera (.npz) to play back instead "
                       "of the device, through the same adapter (empty: the device)")


@dataclasses.dataclass
class HardwareConfig:
    lcm_url: str = spec("udpm://239.241.129.92:20185?ttl=0", "LCM URL shared with the drivers (memq:// for tests)")
    channels: Channels = spec(default_factory=Channels, doc="LCM channel names")
    control_mode: str = spec("position", "position: diff-IK joint positions, the driver's 1 kHz joint loop tracks "
                             "them (franka_driver --control_mode=position); impedance: our Cartesian impedance torques "
                             "without gravity, FCI adds it (--control_mode=torque)", choices=("position", "impedance"))
    control_period: float = spec(0.01, "period of one command cycle (diff-IK step, one LCM command), s",
                                 low=0.001, high=0.05)
    workspace: Workspace = spec(default_factory=Workspace, doc="box every commanded TCP pose must lie in")
    max_speed: float = spec(1.0, "Cartesian speed limit of the TCP reference (diff-IK; 1.0 as in simulation), m/s; "
                            "the arm is held when the measured TCP moves faster than 1.5 x this", low=0.01, high=1.7)
    joint_torque_limits: list[float] = spec(default_factory=lambda: list(PANDA_TORQUE_LIMITS),
                                            doc="commanded torques are clipped to these; a measured torque above one "
                                            "holds the arm, N m", low=0.1, high=87.0, length=7)
    status_timeout: float = spec(0.05, "watchdog: the arm is held when the newest status is older than this, s",
                                 low=0.002, high=1.0)
    connect_timeout: float = spec(2.0, "longest wait for the first arm and hand status, s", low=0.01, high=60.0)
    confirm_first_motion: bool = spec(True, "ask the operator before the first motion of a session")
    camera: RealSense = spec(default_factory=RealSense, doc="the wrist D415 through pyrealsense2")
