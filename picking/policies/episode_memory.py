"""What a greedy policy remembers within one episode, for any policy that wants it (hybrid SAC, the
Berscheid baseline): the actions it tried in the scene as it is (tabu), the actions that achieved nothing
(failed-pose memory) and how many failed in a row. None of it consults the heuristic.

A greedy policy left alone repeats an action that changed nothing until the episode's failure limit: the
scene it sees is the same, so its choice is the same. The memory lets it try something else:

* **tried** (tabu): an action's pixel neighbourhood (``REPEAT_CELLS``) and primitive are skipped until the
  scene changes near it (``tabu``: ``TABU_CHANGED_CELLS`` cells of the ``TABU_WINDOW`` around it moved by
  ``TABU_CHANGE_M``) or, without ``tabu``, anywhere by ``UNCHANGED_M``.
* **failed poses**: an action that the object mask shows achieved nothing (a grasp that took fewer than
  ``HELD_CELLS`` cells out of it, a shift that changed fewer than ``SHIFT_MOVED_CELLS``) is kept for the
  rest of the episode; candidates in the same pose near it (:meth:`EpisodeMemory.like_failed`) go last.

Call :meth:`EpisodeMemory.observe` with each observation before deciding, :meth:`note_scene` with its
heightmap, and :meth:`remember` with the action chosen.
"""

from __future__ import annotations

import numpy as np
import torch

from picking.action_space import Primitive
from picking.policies.pose_code import periodic_code
from picking.primitives import SHIFT_MOVED_CELLS, Action

UNCHANGED_M = 0.002  # m: a heightmap that moved less than this everywhere is the same scene
REPEAT_CELLS = 2  # cells (L1) around an action already tried in the same scene that are skipped
TABU_WINDOW = 4  # cells around a tried action's pixel where a change of the scene lifts its tabu
TABU_CHANGE_M = 0.01  # m of height change that counts as a change there (above the camera's noise)
TABU_CHANGED_CELLS = 3  # cells of the window that must change
HELD_CELLS = 10  # object cells a grasp must take out of the mask to count as holding
# How close a candidate must be to a failed action to count as the same pose:
FAILED_POSE_CELLS = 6.0  # pixel distance (3 cm): a failed grasp nudges its object by 1-2 cm
FAILED_AXIS_DEG = 20.0  # grasps: the closing axes' angle (the hand's half turn is the same axis)
FAILED_TILT = 0.2  # grasps: |sin(pitch) (cos yaw, sin yaw)| apart, ~11 deg of pitch at one yaw
FAILED_PUSH_DEG = 30.0  # shifts: the push directions' angle


class EpisodeMemory:
    """Tried actions, failed actions and the failures in a row of one episode (module docstring)."""

    def __init__(self, tabu: bool = True, failed_poses: bool = True):
        self.tabu = tabu  # lift an action's tabu only where the scene changed near it
        self.failed_poses = failed_poses  # like_failed answers (else it never marks a candidate)
        self.reset()

    def reset(self) -> None:
        self.tried: list[tuple[Primitive, int, int]] = []
        self._tried_height: list[np.ndarray] = []  # the height channel when each was tried
        self._last_height: np.ndarray | None = None
        self.failures_in_a_row = 0  # as the mask shows them
        self.failed: list[Action] = []  # this episode's actions that achieved nothing
        self._previous: tuple[Action, np.ndarray] | None = None  # the last action and the mask it was chosen on

    # -- what the last action did ------------------------------------------------------------------
    def observe(self, mask: np.ndarray | None) -> None:
        """Judges the last action by the object mask now (before this decision)."""
        if self._previous is None or mask is None:
            return
        previous, before = self._previous
        if previous.primitive == Primitive.GRASP:
            worked = int(before.sum()) - int(mask.sum()) >= HELD_CELLS
        else:
            worked = int(np.count_nonzero(mask != before)) >= SHIFT_MOVED_CELLS
        self.failures_in_a_row = 0 if worked else self.failures_in_a_row + 1
        if not worked:
            self.failed.append(previous)

    def chose(self, action: Action, mask: np.ndarray | None) -> None:
        """The action decided on ``mask`` (judged by the next :meth:`observe`)."""
        self._previous = (action, mask.copy()) if mask is not None else None

    # -- tabu ----------------------------------------------------------------------------------------
    def note_scene(self, heightmap: np.ndarray) -> None:
        """Forgets tried actions where (``tabu``) or once (without) the scene changed."""
        height = heightmap[3]
        if self.tabu:
            keep = [k for k, ((_, r, c), before) in enumerate(zip(self.tried, self._tried_height))
                    if not changed_near(before, height, r, c)]
            self.tried = [self.tried[k] for k in keep]
            self._tried_height = [self._tried_height[k] for k in keep]
        elif self._last_height is None or np.abs(height - self._last_height).max() > UNCHANGED_M:
            self.tried, self._tried_height = [], []
        self._last_height = height.copy()

    def was_tried(self, primitive: Primitive, row: int, col: int) -> bool:
        return any(primitive == p and abs(row - r) + abs(col - c) <= REPEAT_CELLS for p, r, c in self.tried)

    def tried_mask(self, primitive: Primitive, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """(N,) bool: :meth:`was_tried` for many pixels at once."""
        out = np.zeros(len(rows), bool)
        for p, r, c in self.tried:
            if p == primitive:
                out |= np.abs(rows - r) + np.abs(cols - c) <= REPEAT_CELLS
        return out

    def untried(self, ranked: list) -> list:
        """``ranked`` items ``(_, primitive, row, col, ...)`` not next to an action tried in this scene (all of
        them when every one is)."""
        fresh = [c for c in ranked if not self.was_tried(c[1], c[2], c[3])]
        return fresh or ranked

    def remember(self, action: Action) -> Action:
        self.tried.append((action.primitive, action.row, action.col))
        self._tried_height.append(self._last_height)
        return action

    # -- failed poses --------------------------------------------------------------------------------
    def like_failed(self, primitive: Primitive, params: np.ndarray, where: np.ndarray) -> np.ndarray:
        """(N,) bool: candidates (normalized ``params`` (N, |a|) at pixels ``where`` (N, 2)) in the same pose
        as an action of this episode that achieved nothing.

        The critic's belief about a pose does not change when the pose fails, and each failed grasp nudges
        its object, which lifts the tabu: without this, one wrong belief about the last object of a bin is
        tried until the episode's failure limit."""
        failed = [a for a in self.failed if a.primitive == primitive]
        similar = np.zeros(len(params), bool)
        if not failed or not self.failed_poses or not len(params):
            return similar
        pose, pose_f = pose_vectors(primitive, params), pose_vectors(primitive, np.array([a.params for a in failed]))
        where = np.asarray(where, np.float64)
        for a, f in zip(failed, pose_f):
            near = np.hypot(where[:, 0] - a.row, where[:, 1] - a.col) <= FAILED_POSE_CELLS
            if primitive == Primitive.GRASP:
                axis = pose[:, :2] @ f[:2] >= np.cos(np.radians(2 * FAILED_AXIS_DEG))  # doubled angles
                same = axis & (np.linalg.norm(pose[:, 2:4] - f[2:4], axis=1) <= FAILED_TILT)
            else:
                same = pose[:, -2:] @ f[-2:] >= np.cos(np.radians(FAILED_PUSH_DEG))
            similar |= near & same
        return similar


def changed_near(before: np.ndarray, after: np.ndarray, row: int, col: int) -> bool:
    """Whether the height moved by TABU_CHANGE_M in TABU_CHANGED_CELLS cells of the window around (row, col)."""
    w = TABU_WINDOW
    window = (slice(max(row - w, 0), row + w + 1), slice(max(col - w, 0), col + w + 1))
    return int((np.abs(after[window] - before[window]) > TABU_CHANGE_M).sum()) >= TABU_CHANGED_CELLS


def pose_vectors(primitive: Primitive, params: np.ndarray) -> np.ndarray:
    """Normalized parameters (N, |a|) -> a periodic pose code (N, k), continuous across the yaw wrap and the
    same for the hand's half turn: grasps (cos 2 yaw, sin 2 yaw, tilt vector, ...); shifts end with the push
    direction (cos, sin). The hybrid SAC critic's input code too."""
    return periodic_code(primitive, torch.as_tensor(np.asarray(params, np.float32))).double().numpy()
