"""What keeps the real arm in bounds: the checks the hardware station runs before a message leaves it and on
every status it receives, the exceptions they raise, and the operator's consent to move.

Each check is a plain function of the scene's limits, so the station and its tests share one definition.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from picking.hardware.config import HardwareConfig

SPEED_MARGIN = 1.5  # the arm is held when the measured TCP speed exceeds this x the reference limit


class SafetyStop(RuntimeError):
    """The arm was held (a hold command was sent) and the station takes no more commands."""


class OutsideWorkspace(ValueError):
    """A commanded TCP pose lies outside the scene's workspace box; nothing was sent."""


class OperatorAbort(RuntimeError):
    """The operator did not confirm the first motion; nothing was sent."""


def check_workspace(p_WT: np.ndarray, hw: HardwareConfig) -> None:
    low, high = np.asarray(hw.workspace.low), np.asarray(hw.workspace.high)
    p = np.asarray(p_WT, dtype=float)
    if not (np.all(np.isfinite(p)) and np.all(p >= low) and np.all(p <= high)):
        raise OutsideWorkspace(f"commanded TCP at {np.round(p, 3).tolist()} m is outside the workspace box "
                               f"low {hw.workspace.low} high {hw.workspace.high} (hardware.workspace); not sent")


def check_status(age: float, tau_measured: np.ndarray, tcp_speed: float, hw: HardwareConfig) -> str | None:
    """Why the arm must be held now, or None: stale status, a joint torque or the TCP speed over its limit."""
    if age > hw.status_timeout:
        return f"arm status is {1e3 * age:.0f} ms old (hardware.status_timeout {1e3 * hw.status_timeout:.0f} ms)"
    over = np.flatnonzero(np.abs(tau_measured) > np.asarray(hw.joint_torque_limits))
    if len(over):
        j = int(over[0])
        return (f"joint {j + 1} torque {tau_measured[j]:.1f} N m exceeds hardware.joint_torque_limits "
                f"{hw.joint_torque_limits[j]} N m")
    if tcp_speed > SPEED_MARGIN * hw.max_speed:
        return f"TCP speed {tcp_speed:.2f} m/s exceeds {SPEED_MARGIN} x hardware.max_speed {hw.max_speed} m/s"
    return None


def ask_operator(question: str) -> bool:
    """The default confirmation: a y/N question on the terminal (the station takes any callable instead)."""
    try:
        return input(f"{question} [y/N] ").strip().lower() in ("y", "yes")
    except EOFError:  # no terminal: no consent
        return False


class WallClock:
    """Real time: the station's pacing clock on hardware (tests pass the robot side's clock instead)."""

    now: Callable[[], float] = staticmethod(time.monotonic)

    @staticmethod
    def sleep_until(t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
