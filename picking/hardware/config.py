"""The scene's ``hardware:`` section: which real cell a scene drives and the limits it must keep.

A scene without it is simulated; with it, ``picking.hardware.station.make_hardware_station`` talks to the
arm and the Franka Hand through RobotLocomotion's drake-franka-driver over LCM (``backend: lcm``) or through
franky (``backend: franky``, libfranka inside it), and to the wrist D415 through pyrealsense2. Loaded
strictly like the rest of the scene (``picking.typed_yaml``): unknown fields, wrong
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
    replay: str = spec("", "the folder of frames recorded with picking-cli run --record-camera to play back instead "
                       "of the device, through the same adapter (empty: the device)")


@dataclasses.dataclass
class Franky:
    hostname: str = spec("", "the arm's FCI address (franky.Robot and franky.Gripper connect to it)")
    realtime: bool = spec(True, "refuse to run without a realtime kernel (franky's RealtimeConfig.Enforce); false "
                          "only for a simulator such as franky-sim")
    translational_stiffness: float = spec(1500.0, "Cartesian impedance tracking (control_mode impedance; 1500 as "
                                          "our simulated controller), N/m",
                                          low=10.0, high=3000.0)
    rotational_stiffness: float = spec(80.0, "Cartesian impedance tracking, rotational, N m/rad", low=1.0, high=300.0)
    joint_stiffness: list[float] = spec(default_factory=lambda: [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0],
                                        doc="joint impedance tracking of the diff-IK reference (control_mode "
                                        "position), N m/rad", low=1.0, high=3000.0, length=7)
    joint_damping: list[float] = spec(default_factory=lambda: [98.0, 98.0, 98.0, 98.0, 63.0, 49.0, 28.0],
                                      doc="its damping, N m s/rad (4 sqrt(stiffness): on franky-sim's FR3 half of "
                                      "this overshot the reference by half its speed)", low=0.0, high=500.0, length=7)
    max_torque_step: float = spec(2.5, "franky's max_delta_tau, its bound on how fast the commanded torques change: "
                                  "measured on franky-sim, 1.0 (franky's default) let them change 0.39 N m per ms and "
                                  "the fast lift oscillated and sank, 2.0 still did; 2.5 (0.98 N m per ms, under "
                                  "libfranka's 1 N m per ms) tracked", low=0.1, high=2.5)
    contact_force: float = spec(30.0, "an external force at the hand above this on any axis (franky's estimate) "
                                "stops the motion (a franky reaction, in its 1 kHz loop) and holds the arm, N",
                                low=5.0, high=150.0)
    collision_torque: float = spec(25.0, "libfranka's collision reflex on every joint's external torque "
                                   "(set_collision_behavior), N m", low=5.0, high=100.0)
    collision_force: float = spec(50.0, "libfranka's collision reflex on the Cartesian external force, N",
                                  low=5.0, high=150.0)
    dynamics_factor: float = spec(0.2, "franky's relative dynamics factor: velocity, acceleration and jerk of its "
                                  "own motions (the hold's stop) scaled by this", low=0.01, high=1.0)
    gripper_speed: float = spec(0.05, "finger speed when opening and grasping, m/s", low=0.01, high=0.2)

    def validate(self) -> None:
        if self.contact_force >= self.collision_force:
            raise ConfigError(f"field 'hardware.franky.contact_force': {self.contact_force} N must be below "
                              f"collision_force {self.collision_force} N (our stop comes before libfranka's reflex)")


@dataclasses.dataclass
class HardwareConfig:
    backend: str = spec("lcm", "how the arm and the hand are driven: lcm (drake-franka-driver over Drake LCM) or "
                        "franky (libfranka through franky-control; docs/hardware.md has which fits which firmware)",
                        choices=("lcm", "franky"))
    lcm_url: str = spec("udpm://239.241.129.92:20185?ttl=0", "LCM URL shared with the drivers (memq:// for tests)")
    channels: Channels = spec(default_factory=Channels, doc="LCM channel names")
    control_mode: str = spec("position", "position: diff-IK joint positions, the driver's 1 kHz joint loop tracks "
                             "them (franka_driver --control_mode=position; with franky its joint impedance tracking); "
                             "impedance: our Cartesian impedance torques without gravity, FCI adds it "
                             "(--control_mode=torque; with franky its Cartesian impedance tracking of the diff-IK pose)",
                             choices=("position", "impedance"))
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
    franky: Franky = spec(default_factory=Franky, doc="the franky backend's connection, controller and limits")

    def validate(self) -> None:
        if self.backend == "franky" and not self.franky.hostname:
            raise ConfigError("field 'hardware.franky.hostname': backend franky needs the arm's FCI address")
