"""Objects against the walls and in the corners: the heuristic's shift search frees what its grasps cannot
reach, and a rejected action moves nothing."""

from __future__ import annotations

import numpy as np
import pytest

from picking import action_space as A
from picking.action_space import Primitive
from picking.policies.heuristic.policy import HeuristicPolicy, _gap_pixels, _wall_gaps

INNER_Y = A.BIN_INNER_SIZE[1] / 2
INNER_X = A.BIN_INNER_SIZE[0] / 2
CUBE = 0.04


def _corner_scene(tmp_path, gap: float) -> str:
    """One 4 cm cube ``gap`` from both the +x and the +y wall."""
    x, y = INNER_X - CUBE / 2 - gap, INNER_Y - CUBE / 2 - gap
    path = tmp_path / f"corner_{int(gap * 1000)}mm.yaml"
    path.write_text("name: corner\nobjects:\n  placement: listed\n  listed:\n"
                    f"    - {{family: cube, size: [{CUBE}], position: [{x}, {y}, 0.021], rpy_deg: [0, 0, 0]}}\n")
    return str(path)


def test_wall_gaps_and_gap_pixels():
    rows, cols = A.HEIGHTMAP_SHAPE
    # A 6 x 6 cell object with its top edge 1 cell from the +y wall (column cols - 1 is the last one).
    region = np.argwhere(np.ones((6, 6), bool)) + [27, cols - 7]
    np.testing.assert_allclose(_wall_gaps(region), [27 * 0.005, (rows - 33) * 0.005, (cols - 7) * 0.005, 0.005])
    mask = np.zeros(A.HEIGHTMAP_SHAPE, bool)
    mask[region[:, 0], region[:, 1]] = True
    towards_minus_y = np.array([[0.0, -1.0]])
    assert _gap_pixels(region, towards_minus_y, mask) == []  # no room between the object and its wall
    # The same object 6 cm from the wall: start pixels between it and the wall, clear of it and of the wall.
    region = region - [0, 11]
    mask[:] = False
    mask[region[:, 0], region[:, 1]] = True
    starts = _gap_pixels(region, towards_minus_y, mask)
    assert starts
    for r, c in starts:
        assert region[:, 1].max() + 3 < c < cols - 4 and region[:, 0].min() <= r <= region[:, 0].max()


def test_heuristic_grasps_a_cube_touching_a_wall(make_env):
    env = make_env("scenes/cube_at_wall.yaml")
    obs, _ = env.reset(0)
    action = HeuristicPolicy(env.validator, seed=0).act(obs)
    assert action.primitive == Primitive.GRASP
    # Only grasps with the fingers closing along the wall, tilted away from it, fit there.
    assert abs(abs(action.physical()["yaw"]) - np.pi / 2) < 0.35 and abs(action.physical()["pitch"]) > 0.2
    _, reward, _, _, info = env.step(action)
    assert info["feasible"] and reward == 1.0


def test_heuristic_shift_moves_a_wall_touching_cube_3cm_off_the_wall(make_env):
    env = make_env("scenes/cube_at_wall.yaml")
    obs, _ = env.reset(0)
    (cube,) = env.station.active_objects()
    start = INNER_Y - (env.station.object_pose_in_bin(cube).translation()[1] + CUBE / 2)
    assert start < 0.003  # touching the +y wall
    action = HeuristicPolicy(env.validator, seed=0).propose_shift(obs)
    assert action is not None and action.primitive == Primitive.SHIFT
    assert np.sin(action.physical()["direction"]) < -0.7  # away from the +y wall
    _, _, _, _, info = env.step(action)
    assert info["feasible"], info["reason"]
    gap = INNER_Y - (env.station.object_pose_in_bin(cube).translation()[1] + CUBE / 2)
    assert gap >= 0.03  # "moves it >= 3 cm from the wall" (it starts 1 mm from it)


def test_heuristic_finds_a_feasible_shift_out_of_a_corner(make_env, tmp_path):
    env = make_env(_corner_scene(tmp_path, 0.04))
    obs, _ = env.reset(0)
    action = HeuristicPolicy(env.validator, seed=0).propose_shift(obs)
    assert action is not None
    assert env.validator.check(action, obs.heightmap).feasible
    k = action.physical()["direction"]
    assert np.cos(k) < 0 and np.sin(k) < 0  # out of the +x/+y corner


def test_a_rejected_action_moves_nothing(make_env):
    # A cube touching both walls of a corner: no pose of the hand reaches it, so what the heuristic
    # proposes there is rejected, and neither the arm nor any object moves.
    env = make_env("scenes/cubes_in_corners.yaml")
    obs, _ = env.reset(0)
    station = env.station
    before = {o.body_name: station.object_pose(o).GetAsMatrix4() for o in station.active_objects()}
    q, t = station.arm_positions(), station.context.get_time()
    policy = HeuristicPolicy(env.validator, seed=0)
    assert policy.propose_shift(obs) is None
    action = policy.act(obs)
    _, reward, _, _, info = env.step(action)
    assert not info["feasible"] and reward == 0.0
    assert station.context.get_time() == t
    np.testing.assert_array_equal(station.arm_positions(), q)
    for obj in station.active_objects():
        np.testing.assert_array_equal(station.object_pose(obj).GetAsMatrix4(), before[obj.body_name])


@pytest.mark.parametrize("primitive", [Primitive.GRASP, Primitive.SHIFT])
@pytest.mark.parametrize("approach", ["vertical", "tool_axis"])
def test_no_accepted_descent_puts_a_finger_into_a_wall(make_env, monkeypatch, primitive, approach):
    """Sampled actions at a wall: whatever the exact check accepts keeps every finger point off the walls
    on the whole descent (the fingers used to be left out there). Along the tilted tool axis the fingers
    come in sideways, and the finger test is what rejects some of those."""
    from picking import primitives
    from picking.primitives import Action, interpolate
    from picking.validation import DESCENT_SAMPLES
    from picking.validation_geometry import transform as _transform

    monkeypatch.setattr(primitives, "APPROACH", approach)
    env = make_env("scenes/can_at_wall.yaml")
    obs, _ = env.reset(0)
    v = env.validator
    rng = np.random.default_rng(0)
    pixels = np.argwhere(obs.mask)
    accepted, finger_rejections = 0, 0
    for _ in range(1500):
        r, c = pixels[rng.integers(len(pixels))]
        result = v.check(Action(primitive, int(r), int(c), rng.uniform(-1, 1, A.ACTION_DIMS[primitive])), obs.heightmap)
        if not result.feasible:
            finger_rejections += "a finger would hit a wall" in result.reason
            continue
        accepted += 1
        fingers = v.finger_points(result.plan.width)
        for s in np.linspace(0, 1, DESCENT_SAMPLES + 1)[1:]:
            X = interpolate(result.plan.pre, result.plan.target, s)
            assert not v._points_hit(_transform(X, fingers), None, floor=False).any()
    assert accepted > 0
    if approach == "tool_axis" and primitive == Primitive.GRASP:
        assert finger_rejections > 0


def test_min_tcp_height_matches_the_finger_model(make_env):
    """The TCP floor of a tilted hand (action_space.min_tcp_height) keeps the lowest point of the model's finger
    collision shapes exactly FLOOR_CLEARANCE above the floor."""
    env = make_env("scenes/cube_center.yaml")
    v = env.validator
    rng = np.random.default_rng(0)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-0.5, 0.5), rng.uniform(-0.7, 0.7), rng.uniform(-np.pi / 2, np.pi / 2)
        width = rng.uniform(0.0, 0.08)
        R = A.gripper_rotation(roll, pitch, yaw)
        fingers = v.finger_points(width)
        lowest = (fingers @ R.T)[:, 2].min()  # relative to the TCP
        expected = max(A.FLOOR_CLEARANCE - lowest, A.MIN_TCP_HEIGHT)
        assert abs(float(A.min_tcp_height(R, width)) - expected) < 1e-6
    assert float(A.min_tcp_height(A.gripper_rotation(0.0, 0.0, 0.3), 0.05)) == pytest.approx(A.MIN_TCP_HEIGHT)
