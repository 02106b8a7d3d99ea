"""The scene format: a typed scenario loaded from YAML (see scenes/README.md for every field).

A scenario says which objects are spawned and how, the physics settings, the wrist camera and its
hand-eye extrinsic, and the episode limits. Every field has a documented default, so a scene file only
lists what it changes. ``load_scenario`` rejects unknown fields, wrong types and out-of-range values with
a :class:`~picking.typed_yaml.ConfigError` that names the file and the field.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from picking import typed_yaml
from picking.hardware.config import D415_MODES, HardwareConfig
from picking.objects import FAMILIES, TRAINING_FAMILIES
from picking.typed_yaml import ConfigError, spec


def _data_dir(name: str) -> Path:
    """The project's ``name`` folder (scenes, models): inside the installed package where a wheel put it
    (package data), else beside the package in a checkout (an editable install or a plain source tree)."""
    here = Path(__file__).resolve().parent
    installed = here / name
    return installed if installed.is_dir() else here.parent / name


SCENES_DIR = _data_dir("scenes")
MODELS_DIR = _data_dir("models")


@dataclasses.dataclass
class Pose:
    xyz: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], doc="translation, metres",
                            low=-2.0, high=2.0, length=3)
    rpy_deg: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], doc="roll, pitch, yaw, degrees",
                                low=-360.0, high=360.0, length=3)


@dataclasses.dataclass
class Physics:
    time_step: float = spec(0.005, "discrete plant step, seconds (5 ms held every grasp in our tests)",
                            low=0.0005, high=0.01)
    contact_model: str = spec("hydroelastic_with_fallback", "Drake contact model",
                              choices=("hydroelastic_with_fallback", "hydroelastic", "point"))
    discrete_contact_approximation: str = spec("lagged", "Drake discrete contact approximation",
                                               choices=("sap", "lagged", "similar"))
    object_sleep: bool = spec(False, "ours: objects at rest that nothing moving is near are frozen (joint locked) "
                              "until the robot or a moving object comes within sleep_margin (picking/sleeping.py); "
                              "false: every object is simulated at every step")
    sleep_margin: float = spec(0.01, "object_sleep: distance, m, at which the robot or a moving object wakes an object",
                               low=0.002, high=0.1)
    sleep_speed: float = spec(0.005, "object_sleep: an object slower than this, m/s, counts as at rest",
                              low=0.0005, high=0.05)
    sleep_after: float = spec(0.1, "object_sleep: seconds at rest before an object sleeps",
                              low=0.01, high=2.0)


@dataclasses.dataclass
class ListedObject:
    family: str = spec("cube", "object family", choices=tuple(FAMILIES))
    size: list[float] = spec(default_factory=list, doc="the family's size parameters, metres (see objects.py)",
                             low=0.005, high=0.2)
    position: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.05],
                                 doc="position in the source bin frame (origin at the inner floor centre), m",
                                 low=-0.3, high=0.5, length=3)
    rpy_deg: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], doc="orientation, degrees",
                                low=-360.0, high=360.0, length=3)

    def validate(self) -> None:
        fam = FAMILIES[self.family]
        if len(self.size) != len(fam.dims):
            raise ConfigError(f"field 'size' of a {self.family}: expected {len(fam.dims)} values "
                              f"({', '.join(fam.dims)}), got {len(self.size)}")
        for name, value, lo, hi in zip(fam.dims, self.size, fam.low, fam.high):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise ConfigError(f"field 'size' of a {self.family}: {name} {value} is out of range; "
                                  f"allowed [{lo}, {hi}]")


@dataclasses.dataclass
class Objects:
    placement: str = spec("random", "random: dropped from random poses above the bin; close_to_wall: "
                          "spawned in a band along the walls; mixed (ours, for training): each episode one of "
                          "the two, close_to_wall with probability close_to_wall_share; listed: exactly the "
                          "objects in `listed`", choices=("random", "close_to_wall", "mixed", "listed"))
    count: list[int] = spec(default_factory=lambda: [4, 4], doc="min and max objects per episode",
                            low=1, high=10, length=2)
    families: list[str] = spec(default_factory=lambda: list(TRAINING_FAMILIES),
                               doc="families to draw from", choices=tuple(FAMILIES))
    pool_per_family: int = spec(6, "bodies of distinct sizes built per family; an episode draws from them "
                                "(the diagram is built once, so sizes are drawn when it is built)", low=1, high=12)
    drop_height: list[float] = spec(default_factory=lambda: [0.04, 0.20],
                                    doc="height of the lowest point above the floor when dropped, m",
                                    low=0.0, high=0.4, length=2)
    wall_band: float = spec(0.05, "close_to_wall: max distance of an object's centre from its wall, m",
                            low=0.01, high=0.15)
    close_to_wall_share: float = spec(0.5, "mixed: probability that an episode's objects are placed close to "
                                      "the walls (else dropped at random)", low=0.0, high=1.0)
    listed: list[ListedObject] = spec(default_factory=list, doc="objects for placement: listed")

    def validate(self) -> None:
        if self.count[0] > self.count[1]:
            raise ConfigError(f"field 'objects.count': min {self.count[0]} is above max {self.count[1]}")
        if self.drop_height[0] > self.drop_height[1]:
            raise ConfigError("field 'objects.drop_height': min is above max")
        if not self.families:
            raise ConfigError("field 'objects.families': needs at least one family")
        if self.placement == "listed" and not self.listed:
            raise ConfigError("field 'objects.listed': placement is 'listed' but no objects are listed")
        if self.placement != "listed" and self.listed:
            raise ConfigError("field 'objects.listed': only allowed with placement 'listed'")


@dataclasses.dataclass
class DepthNoise:
    enabled: bool = spec(False, "add D415-like depth noise and holes")
    stddev_at_1m: float = spec(0.002, "depth noise standard deviation at 1 m, grows with depth^2, m",
                               low=0.0, high=0.05)
    hole_fraction: float = spec(0.01, "fraction of pixels dropped (no depth)", low=0.0, high=0.5)


@dataclasses.dataclass
class Camera:
    width: int = spec(424, "image width, px (a D415 mode)", low=64, high=1280)
    height: int = spec(240, "image height, px", low=48, high=720)
    fov_y_deg: float = spec(40.0, "vertical field of view; 40 deg at 424x240 gives the D415's ~65 deg "
                            "horizontal", low=10.0, high=90.0)
    depth_range: list[float] = spec(default_factory=lambda: [0.16, 2.0], doc="valid depth, m",
                                    low=0.01, high=10.0, length=2)
    extrinsic: Pose = spec(default_factory=lambda: Pose(xyz=[0.065, 0.0, 0.04], rpy_deg=[0.0, 0.0, 90.0]),
                           doc="pose of the D415 (its depth_optical frame) in the panda_hand frame: the hand-eye "
                           "calibration")
    calibration_error: Pose = spec(default_factory=Pose, doc="simulation only: the cell believes the camera at "
                                   "extrinsic * this pose (a miscalibration, to measure its cost); identity by default")
    observation_height: float = spec(0.55, "camera height above the source bin floor when capturing, m",
                                     low=0.3, high=0.8)
    noise: DepthNoise = spec(default_factory=DepthNoise, doc="depth noise model")

    def validate(self) -> None:
        if self.depth_range[0] >= self.depth_range[1]:
            raise ConfigError("field 'camera.depth_range': near must be below far")


@dataclasses.dataclass
class Settle:
    max_time: float = spec(2.0, "longest simulated settling after a drop, s", low=0.1, high=10.0)
    speed_threshold: float = spec(0.02, "objects count as settled below this speed, m/s", low=0.001, high=1.0)
    max_respawns: int = spec(5, "respawn rounds for objects that end outside the bin", low=0, high=20)


@dataclasses.dataclass
class Hand:
    grasp_force: float = spec(40.0, "finger force limit while grasping, N (Franka Hand: up to 70)",
                              low=5.0, high=70.0)


@dataclasses.dataclass
class Episode:
    max_consecutive_failures: int = spec(10, "truncate after this many failed actions in a row (paper)",
                                         low=1, high=100)
    max_actions_per_object: int = spec(5, "action cap: truncate after this many actions per object", low=1,
                                       high=50)


@dataclasses.dataclass
class Robot:
    model: str = spec("panda", "the arm: panda (Franka Emika Panda) or fr3 (Franka Research 3: the same "
                      "kinematics, its own joint limits, which IK, validation and the reachability map then keep)",
                      choices=("panda", "fr3"))


@dataclasses.dataclass
class Board:
    enabled: bool = spec(False, "lay a ChArUco calibration board on the source bin's floor (picking-cli calibrate)")
    squares: list[int] = spec(default_factory=lambda: [7, 5], doc="chessboard squares along the board's x and y",
                              low=3, high=20, length=2)
    square: float = spec(0.035, "side of one square, m", low=0.005, high=0.1)
    marker: float = spec(0.026, "side of the ArUco marker in a white square, m", low=0.003, high=0.09)
    xy: list[float] = spec(default_factory=lambda: [0.0, 0.0], doc="board centre in the source bin frame, m",
                           low=-0.2, high=0.2, length=2)
    yaw_deg: float = spec(90.0, "board x axis from the bin's x axis, degrees (90: its long side along the bin's)",
                          low=-180.0, high=180.0)

    def validate(self) -> None:
        if self.marker >= self.square:
            raise ConfigError("field 'board.marker': must be smaller than board.square")


@dataclasses.dataclass
class Scenario:
    name: str = spec("random", "a short name for logs")
    physics: Physics = spec(default_factory=Physics, doc="physics settings")
    objects: Objects = spec(default_factory=Objects, doc="what is spawned and how")
    camera: Camera = spec(default_factory=Camera, doc="the wrist D415")
    settle: Settle = spec(default_factory=Settle, doc="settling after spawn")
    robot: Robot = spec(default_factory=Robot, doc="the arm")
    hand: Hand = spec(default_factory=Hand, doc="the Franka Hand")
    episode: Episode = spec(default_factory=Episode, doc="episode limits")
    board: Board = spec(default_factory=Board, doc="a calibration board in the source bin (off by default)")
    hardware: HardwareConfig | None = spec(None, "the real cell this scene drives (absent: simulated); see docs/hardware.md")
    source: str = spec("<defaults>", "where this scenario came from (set by the loader)")

    def validate(self) -> None:
        mode = (self.camera.width, self.camera.height)
        if self.hardware is not None and mode not in D415_MODES:
            raise ConfigError(f"field 'camera.width'/'camera.height': {mode[0]}x{mode[1]} is not a D415 mode; "
                              f"with a hardware section choose one of {', '.join(f'{w}x{h}' for w, h in D415_MODES)}")


def scene_names() -> list[str]:
    """The scenes that exist in ``scenes/``, by bare name."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.yaml"))


def load_scenario(path: str | Path) -> Scenario:
    """Loads a scene file; a bare name like ``random`` means ``scenes/random.yaml``."""
    p = Path(path)
    if not p.suffix and not p.exists():
        p = SCENES_DIR / f"{p}.yaml"
        if not p.is_file():
            raise ConfigError(f"unknown scene {typed_yaml.show(str(path))} (no {p}); the scenes in "
                              f"{SCENES_DIR}: {', '.join(scene_names())}; or give the path of a .yaml file")
    scenario = typed_yaml.load(Scenario, p)
    scenario.source = str(p)
    return scenario
