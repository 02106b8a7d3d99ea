"""Shift lookahead (ours, ``shift_lookahead``): the predicted move of a push, the heightmap it leaves, and the
decision that runs the shift whose outcome Phi_1 rates most graspable."""

from __future__ import annotations

import math
import types

import numpy as np

from picking import action_space as A
from picking.action_space import Primitive
from picking.policies.hybrid_sac import HybridSAC
from picking.policies.hybrid_sac.configuration import DECISION_MODES, HybridSACConfig
from picking.policies.hybrid_sac.lookahead import DRAG_SHARE, LONG_MOVE_CELLS, PUSH_SHARE, moved_heightmap, predicted_moves
from picking.policies.hybrid_sac.policy import HybridSACPolicy
from tests.test_hybrid_sac import SMALL, RejectRows, small_config


def shift(distance: float, direction: float) -> np.ndarray:
    return A.normalize(Primitive.SHIFT, np.array([0.0, 0.0, 0.0, distance, direction]))


def cube_at_the_wall() -> np.ndarray:
    labels = np.zeros(A.HEIGHTMAP_SHAPE, np.int32)
    labels[20:30, 0:10] = 1  # a 5 cm cube against the -y wall (column 0)
    return labels


def test_a_push_moves_the_object_it_reaches_and_stops_at_the_wall():
    labels = cube_at_the_wall()
    pixels = np.array([[25, 20], [25, 20], [25, 5], [35, 5]])
    params = np.stack([shift(0.08, -math.pi / 2),  # towards the cube, into the wall: it cannot move
                       shift(0.08, math.pi / 2),  # away from it: nothing is touched
                       shift(0.08, math.pi / 2),  # on its top, off the wall: dragged part of the push
                       shift(0.06, math.pi)])  # from beside it along the wall: pushed the rest of the push
    label, move = predicted_moves(labels, pixels, params)
    assert label.tolist() == [1, 0, 1, 1]
    np.testing.assert_allclose(move, [[0, 0], [0, 0], [0, DRAG_SHARE * 16], [-PUSH_SHARE * 8, 0]], atol=1e-6)


def test_the_moved_heightmap_carries_the_object_and_leaves_floor():
    labels = cube_at_the_wall()
    heightmap = np.zeros((4, *A.HEIGHTMAP_SHAPE), np.float32)
    heightmap[:3] = 0.3
    heightmap[3, labels == 1] = 0.05
    heightmap[:3, labels == 1] = 0.9
    out = moved_heightmap(heightmap, labels, 1, np.array([0.0, 8.0]))
    assert np.all(out[3, 20:30, 8:18] == 0.05) and np.all(out[:3, 20:30, 8:18] == np.float32(0.9))
    assert np.all(out[3, 20:30, 0:8] == 0.0) and np.all(out[:3, 20:30, 0:8] == np.float32(0.3))
    assert np.all(heightmap[3, labels == 1] == 0.05)  # the observation's own heightmap is untouched


def test_near_shifts_run_the_shift_whose_outcome_phi1_rates_graspable(monkeypatch):
    """Phi_1 here rates a grasp by how far its pixel is from the -y wall (column 0); Phi_0 values every grasp
    above every shift, and short pushes a little above long ones. An object at that wall, whose grasps are
    unlikely: with the lookahead the shift runs that moves it far from the wall, not the push Phi_0 prefers;
    when no move gives the least gain, the unlikely grasp runs."""
    mask = np.zeros(SMALL, bool)
    mask[6:10, 0:4] = True
    heightmap = np.zeros((4, *SMALL), np.float32)
    heightmap[3, mask] = 0.04
    obs = types.SimpleNamespace(heightmap=heightmap, mask=mask)
    assert "shift_lookahead" not in DECISION_MODES["networks"] and HybridSACConfig().shift_lookahead == 0.0

    def critic(embedding, primitive, t, where, params, bf16=None):
        if t == 1:
            return np.asarray(where)[:, 1] / (2.0 * SMALL[1])  # below the grasp floor (0.25) at the wall
        if primitive == Primitive.GRASP:
            return np.full(len(params), 10.0)
        return 1.0 - 0.01 * np.asarray(params)[:, 3]  # Phi_0 prefers short pushes, by a little

    def decide(least_gain, seed=3):
        agent = HybridSAC(small_config(**{"use_bf16": False, **DECISION_MODES["networks"],
                                          "shift_lookahead": least_gain}))
        monkeypatch.setattr(agent, "critic_values", critic)
        return HybridSACPolicy(agent, RejectRows(99), seed=seed).act(obs)

    for seed in range(4):
        action = decide(0.01, seed)  # any move off the wall gains that much
        assert (action.primitive, action.source) == (Primitive.SHIFT, "sampled")
        label, move = predicted_moves(mask.astype(np.int32), np.array([[action.row, action.col]]), action.params[None])
        assert label[0] == 1 and np.hypot(*move[0]) >= LONG_MOVE_CELLS and abs(move[0, 0]) < move[0, 1]  # off the wall
    assert decide(0.4).primitive == Primitive.GRASP  # no move raises Phi_1 by 0.4 here
