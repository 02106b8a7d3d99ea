"""Shift lookahead (ours, ``shift_lookahead``): which shift makes an object graspable, asked of the grasp
critic Phi_1 on the heightmap the shift is predicted to leave.

Phi_0's value of a shift is flat (docs/learner.md, "Why Phi_0 does not pay for shifts": after almost any shift
some object is graspable, so its target cannot tell the shifts that help from those that do not). Phi_1, trained
on whether grasps held, tells a graspable object from one at a wall. So for the candidate shifts the lookahead
predicts which object each moves and how far (the push's path across the object mask, clipped at the walls:
an object pushed into a wall slides along it), moves that object's cells in a copy of the heightmap, and
scores the outcome by Phi_1's best batch-feasible grasp on the moved object, against the same score where the
object is now. Shifts with the same predicted outcome (object, direction, short or long) share it; the long
moves go first, the outcome of each group's best shift by the critic stands for it, and at most
LOOKAHEAD_OUTCOMES heightmaps per decision are scored, in one encoder batch."""

from __future__ import annotations

import cv2
import numpy as np

from picking import action_space as A
from picking.action_space import Primitive

from .search import search_grid

# Shares of the push an object moves when the hand lands on it (a drag) and of the rest of the push when the
# fingers reach it from beside: the medians on the one command's demonstrations, 0.206 and 0.227 of 624 and 229
# single-object shifts (benchmarks/lookahead_moves.py; docs/results/lookahead/moves.json).
DRAG_SHARE = 0.2
PUSH_SHARE = 0.2
FINGER_CELLS = 2  # half the closed fingers' width (1 cm): a push sweeps the object mask grown by this
MOVE_CELLS = 1  # a predicted move shorter than this (cells) moves nothing
LONG_MOVE_CELLS = 3  # moves of an object in one of 8 directions are one outcome, those from 1.5 cm on another
LOOKAHEAD_OUTCOMES = 8  # outcomes scored per decision (one encoder batch of 8 heightmaps, ~35 ms here)
SCORE_PIXELS = 12  # cells of a moved object (a 2-cell lattice, nearest its centre) where Phi_1's grasp grid runs


def predicted_moves(labels: np.ndarray, pixels: np.ndarray, params: np.ndarray, drag_share: float = DRAG_SHARE,
                    push_share: float = PUSH_SHARE) -> tuple[np.ndarray, np.ndarray]:
    """Per candidate shift (normalized ``params`` (N, 5) at ``pixels`` (N, 2)): the object it moves (its label
    in ``labels``, 0: none) and the move (N, 2) in cells (rows, cols), clipped so the object stays in the bin.
    A hand that lands on an object drags it ``drag_share`` of the push; one that lands beside it pushes it
    ``push_share`` of the rest of the push after the fingers reach it."""
    shape = np.array(labels.shape)
    physical = A.denormalize(Primitive.SHIFT, params)
    cells, direction = physical[:, 3] / A.RESOLUTION, physical[:, 4]
    unit = np.stack([np.cos(direction), np.sin(direction)], 1)  # rows along x, cols along y
    kernel = np.ones((2 * FINGER_CELLS + 1,) * 2, np.uint8)
    swept = cv2.dilate(labels.astype(np.uint16), kernel).astype(np.int64)  # where the fingers touch an object
    steps = np.arange(int(np.ceil(cells.max())) + 1)
    path = np.rint(pixels[:, None, :] + steps[None, :, None] * unit[:, None, :]).astype(np.int64)  # (N, S, 2)
    inside = ((path >= 0) & (path < shape)).all(-1) & (steps[None] <= cells[:, None])
    path = np.clip(path, 0, shape - 1)
    touched = np.where(inside, swept[path[..., 0], path[..., 1]], 0)
    first = np.argmax(touched > 0, axis=1)
    landed = labels[pixels[:, 0], pixels[:, 1]]
    label = np.where(landed > 0, landed, touched[np.arange(len(first)), first])
    travel = np.where(landed > 0, drag_share * cells, np.where(label > 0, push_share * (cells - first), 0.0))
    move = travel[:, None] * unit
    for k in np.unique(label[label > 0]):  # an object stops at the walls, sliding along them
        rows, cols = np.nonzero(labels == k)
        low, high = -np.array([rows.min(), cols.min()]), shape - 1 - np.array([rows.max(), cols.max()])
        move[label == k] = np.clip(move[label == k], low, high)
    return label, move


def moved_heightmap(heightmap: np.ndarray, labels: np.ndarray, label: int, move: np.ndarray) -> np.ndarray:
    """``heightmap`` with the object ``label``'s cells (and a one-cell ring, its edges the mask may miss) moved
    by ``move`` cells; the cells it leaves take the bare floor's median colour and height."""
    region = cv2.dilate((labels == label).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    out = heightmap.copy()
    out[:, region] = np.median(heightmap[:, labels == 0], axis=1)[:, None]
    rows, cols = np.nonzero(region)
    dr, dc = np.rint(move).astype(int)
    to_r, to_c = np.clip(rows + dr, 0, labels.shape[0] - 1), np.clip(cols + dc, 0, labels.shape[1] - 1)
    out[:, to_r, to_c] = heightmap[:, rows, cols]
    return out


def score_pixels(cells: np.ndarray) -> np.ndarray:
    """Up to SCORE_PIXELS of an object's cells (K, 2) on a 2-cell lattice, nearest its centre."""
    lattice = cells[(cells[:, 0] % 2 == 0) & (cells[:, 1] % 2 == 0)]
    lattice = lattice if len(lattice) else cells
    return lattice[np.argsort(((lattice - cells.mean(0)) ** 2).sum(1), kind="stable")[:SCORE_PIXELS]]


def best_grasp(agent, validator, heightmap: np.ndarray, embedding, cells: np.ndarray) -> float:
    """Phi_1's best success probability over its grasp grid at :func:`score_pixels` of ``cells``, among the
    grasps the batch check passes on ``heightmap`` (0 when none does)."""
    grid = search_grid(Primitive.GRASP)
    pixels = score_pixels(cells)
    where, params = np.repeat(pixels, len(grid), axis=0), np.tile(grid, (len(pixels), 1))
    ok = np.asarray(validator.batch_feasible(Primitive.GRASP, params, heightmap, where), bool)
    if not ok.any():
        return 0.0
    return float(agent.critic_values(embedding, Primitive.GRASP, agent.horizon - 1, where[ok], params[ok],
                                     bf16=False).max())


def lookahead_gains(agent, validator, heightmap: np.ndarray, mask: np.ndarray, pixels: np.ndarray,
                    params: np.ndarray, values: np.ndarray, embedding) -> np.ndarray:
    """(N,) for candidate shifts ranked by the critic's ``values``: how much Phi_1's best grasp on the object a
    shift moves rises by its predicted outcome (``embedding``: Phi_1's grasp embedding of ``heightmap``);
    NaN where the outcome was not scored (no object moves, or beyond the LOOKAHEAD_OUTCOMES first)."""
    _, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    label, move = predicted_moves(labels, pixels, params)
    length = np.hypot(move[:, 0], move[:, 1])
    octant = np.rint(np.arctan2(move[:, 1], move[:, 0]) / (np.pi / 4)).astype(int) % 8
    outcomes: dict[tuple[int, int, bool], list[int]] = {}  # (label, direction, long) -> candidates, best first
    for i in np.argsort(-values, kind="stable"):
        if label[i] > 0 and length[i] >= MOVE_CELLS:
            outcomes.setdefault((int(label[i]), int(octant[i]), bool(length[i] >= LONG_MOVE_CELLS)), []).append(int(i))
    # the long moves first (8 directions of one object), each group in order of its best candidate's value
    chosen = sorted(outcomes.items(), key=lambda item: not item[0][2])[:LOOKAHEAD_OUTCOMES]
    gains = np.full(len(params), np.nan)
    if not chosen:
        return gains
    maps = [moved_heightmap(heightmap, labels, k, move[members[0]]) for (k, *_), members in chosen]
    embeddings = agent.embedding(np.stack(maps), Primitive.GRASP, agent.horizon - 1, bf16=False)
    now = {k: best_grasp(agent, validator, heightmap, embedding, np.argwhere(labels == k))
           for k in {k for (k, *_), _ in chosen}}
    for j, ((k, *_), members) in enumerate(chosen):
        cells = np.clip(np.argwhere(labels == k) + np.rint(move[members[0]]).astype(int), 0,
                        np.array(labels.shape) - 1)
        gains[members] = best_grasp(agent, validator, maps[j], embeddings[j:j + 1], cells) - now[k]
    return gains
