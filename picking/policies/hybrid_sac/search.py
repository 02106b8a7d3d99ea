"""The parameter sets the greedy decision's searches score with the critic (``HybridSACPolicy``): the critic
search's fixed grid, the orientation search's variants of the actor's pose, and the sampled search's draws."""

from __future__ import annotations

import numpy as np

from picking import action_space as A
from picking.action_space import Primitive

_GRIDS: dict[tuple[Primitive, bool], np.ndarray] = {}
SHIFT_GRID_ROLLS_DEG = (15, -15, 30, -30)  # shift_grid_rolls: rolls at +-25 degrees of pitch, 8 cm pushes


def search_grid(primitive: Primitive, shift_rolls: bool = False) -> np.ndarray:
    """Normalized parameter grid of the critic search. Grasp: 8 yaws x 5 pitches x 2 widths. Shift: 8 push
    directions x hand yaw along / across the push x 5 pitches x 2 distances, no roll; with ``shift_rolls``
    (ours) also rolled: the same directions and yaws x pitch +-25 x SHIFT_GRID_ROLLS_DEG, 8 cm (a rolled
    housing reaches along a wall where an upright one meets it)."""
    primitive = Primitive(primitive)
    shift_rolls = shift_rolls and primitive == Primitive.SHIFT
    if (primitive, shift_rolls) not in _GRIDS:
        rows = []
        if primitive == Primitive.GRASP:
            for yaw in np.linspace(-np.pi / 2, np.pi / 2, 8, endpoint=False):
                for pitch in np.radians([0, 15, -15, 30, -30]):
                    for width in (0.05, 0.08):
                        rows.append([pitch, yaw, width])
        else:
            for direction in np.linspace(-np.pi, np.pi, 8, endpoint=False):
                for turn in (0.0, np.pi / 2):
                    for pitch_deg in (0, 20, -20, 30, -30):
                        yaw, roll, pitch = A.wrap_yaw(direction + turn, 0.0, np.radians(pitch_deg))
                        for distance in (0.05, 0.08):
                            rows.append([roll, pitch, yaw, distance, direction])
                    for pitch_deg in (25, -25) if shift_rolls else ():
                        for roll_deg in SHIFT_GRID_ROLLS_DEG:
                            yaw, roll, pitch = A.wrap_yaw(direction + turn, np.radians(roll_deg), np.radians(pitch_deg))
                            rows.append([roll, pitch, yaw, 0.08, direction])
        _GRIDS[primitive, shift_rolls] = np.array([A.normalize(primitive, np.array(r)) for r in rows])
    return _GRIDS[primitive, shift_rolls]


def actor_draws(maps: dict, where: np.ndarray, uniform: np.ndarray, rng, draws: str) -> np.ndarray:
    """``stuck_draws`` (ours): the sampled search's parameters at ``where`` drawn from the actor's squashed
    Gaussian there (``"actor"``), or its first half so and the rest ``uniform`` (``"mixed"``)."""
    k = len(where) if draws == "actor" else len(where) // 2
    mean = maps["mean"][0].numpy()[:, where[:k, 0], where[:k, 1]].T
    std = np.exp(maps["log_std"][0].numpy()[:, where[:k, 0], where[:k, 1]].T)
    return np.vstack([np.tanh(mean + std * rng.standard_normal(mean.shape)), uniform[k:]])


def orientation_variants(primitive: Primitive, normalized: np.ndarray) -> list[np.ndarray]:
    """The actor's parameters with other tilts and yaws (normalized), the actor's own first."""
    physical = A.denormalize(primitive, normalized)
    yaw_i, (roll_i, pitch_i) = A.YAW_INDEX[primitive], A.ROLL_PITCH_INDEX[primitive]
    out = [np.asarray(normalized, dtype=np.float64)]
    for d_yaw in (0.0, np.pi / 4, -np.pi / 4, np.pi / 2):
        for pitch in np.radians([0, 15, -15, 30, -30]):
            v = physical.copy()
            yaw, roll, pitch_w = A.wrap_yaw(v[yaw_i] + d_yaw, v[roll_i] if roll_i is not None else 0.0, pitch)
            v[yaw_i], v[pitch_i] = yaw, pitch_w
            if roll_i is not None:
                v[roll_i] = roll
            out.append(A.normalize(primitive, v))
    return out
