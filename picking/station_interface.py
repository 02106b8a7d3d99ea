"""What the code above a station may use of it, whether the station is simulated or real hardware.

:class:`Station` is the port boundary: commands in (a TCP pose, a finger width), measurements out (the
README's ports), the station's clock, and ``advance``, which lets the drivers run for a while (a simulator
steps; hardware waits). ``tcp_pose`` is *measured*: forward kinematics of the measured joint positions
through the robot model (:mod:`picking.robot`), never a simulator's ground truth, so a real arm gives the
same answer. Executing a primitive (:class:`picking.execution.Executor`) needs nothing else.

What only a simulator can do (spawning and settling objects, teleporting the arm, reading true object poses)
is :class:`SimulatedStation`'s; code that uses it says so and degrades where it is missing (the executor's
``teleport`` mode and its name of the held object).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from pydrake.all import RigidTransform


@runtime_checkable
class Station(Protocol):
    X_W_source_bin: RigidTransform  # the source bin's frame in the robot base (world) frame
    X_W_place_bin: RigidTransform

    def command(self, X_WT: RigidTransform | None = None, width: float | None = None) -> None:
        """Sets the commanded TCP pose and/or finger opening (held until changed)."""

    def output(self, name: str) -> Any:
        """The current value of an output port (``arm.position_measured``, ``hand.width_measured``, ...)."""

    def advance(self, duration: float) -> None:
        """Lets the drivers track the commands for ``duration`` seconds of the station's clock."""

    def time(self) -> float:
        """The station's clock, s."""

    def tcp_pose(self) -> RigidTransform:
        """The measured TCP pose: forward kinematics of ``arm.position_measured``."""

    def tcp_commanded(self) -> RigidTransform | None:
        """The TCP pose last commanded (None before the first command)."""

    def arm_positions(self) -> np.ndarray:
        """The measured joint positions, rad."""

    def capture(self) -> dict:
        """One wrist camera frame: ``rgb``, ``depth`` and the camera pose ``X_WC``."""

    def intrinsics(self):
        """The wrist camera's pinhole model (:class:`picking.perception.Intrinsics`)."""


@runtime_checkable
class SimulatedStation(Station, Protocol):
    """A :class:`Station` that can also do what only a simulator can."""

    def set_arm(self, q: np.ndarray, width: float | None = None) -> None: ...

    def active_objects(self) -> list: ...

    def object_pose(self, obj) -> RigidTransform: ...

    def reset(self, seed: int) -> dict: ...
