"""Primitives end to end in the simulator: scripted grasps and shifts, and validation before motion."""

from __future__ import annotations

import numpy as np
import pytest

from picking import action_space as A
from picking.action_space import Primitive
from picking.primitives import Action


def grasp_action(x, y, yaw=0.0, pitch=0.0, width=0.07) -> Action:
    r, c = A.xy_to_pixel(x, y)
    yaw, _, pitch = A.wrap_yaw(yaw, 0.0, pitch)
    return Action(Primitive.GRASP, r, c, A.normalize(Primitive.GRASP, [pitch, yaw, width]), source="script")


def test_grasp_at_a_centred_cube_holds_it(make_env):
    env = make_env("scenes/cube_center.yaml")
    env.reset(0)
    (cube,) = env.station.active_objects()
    action = grasp_action(0.0, 0.0, yaw=0.0, width=0.07)
    validation = env.validator.check(action, env.observation.heightmap)
    assert validation.feasible, validation.reason
    outcome = env.executor.run(validation.plan, validation.joint_path[0])
    assert outcome.success and outcome.held == cube.body_name
    # The cube is between the fingertips, lifted with the hand.
    offset = env.station.object_pose(cube).translation() - env.station.tcp_pose().translation()
    assert np.linalg.norm(offset) < 0.03
    assert env.station.object_pose(cube).translation()[2] > 0.15


def test_grasp_over_empty_floor_fails(make_env):
    env = make_env("scenes/cube_center.yaml")
    env.reset(0)
    # Floor 8 cm from the cube, where a top-down hand fits between the walls.
    _, reward, _, _, info = env.step(grasp_action(0.08, 0.05, yaw=0.0))
    assert info["feasible"], info["reason"]
    assert not info["success"] and reward == 0.0 and info["objects_left"] == 1 and info["failed"]


def test_grasp_into_a_wall_is_rejected_without_moving(make_env):
    env = make_env("scenes/cube_center.yaml")
    env.reset(0)
    q_before, t_before = env.station.arm_positions(), env.station.context.get_time()
    # 8 mm from the +y wall with the hand's 20 cm side across it: the hand would hit the wall.
    _, reward, _, _, info = env.step(grasp_action(0.0, 0.192, yaw=0.0))
    assert not info["feasible"] and info["failed"] and reward == 0.0
    assert "collide" in info["reason"] or "hit" in info["reason"]
    assert env.station.context.get_time() == t_before
    np.testing.assert_array_equal(env.station.arm_positions(), q_before)


def test_shift_moves_an_object_away_from_the_wall(make_env):
    env = make_env("scenes/cube_at_wall.yaml")
    env.reset(0)
    (cube,) = env.station.active_objects()
    before = env.station.object_pose_in_bin(cube).translation()
    r, c = A.xy_to_pixel(before[0], before[1])
    distance = 0.05
    # Press on the cube's top and drag it towards -y, the hand tilted away from the wall.
    action = Action(Primitive.SHIFT, r, c, A.normalize(
        Primitive.SHIFT, [0.0, np.radians(20), -np.pi / 2, distance, -np.pi / 2]), source="script")
    _, reward, _, _, info = env.step(action)
    assert info["feasible"], info["reason"]
    moved = env.station.object_pose_in_bin(cube).translation() - before
    assert reward == 0.0 and info["effective"]
    assert -moved[1] > 0.4 * distance and -moved[1] < 1.5 * distance
    assert abs(moved[0]) < 0.02


def _long_axis_yaw(obj, X) -> float:
    fam = obj.family
    if fam.shape == "box":
        axis = np.argmax(fam.box_size(obj.size))
    elif fam.shape == "cylinder":
        axis = 2
    else:
        return 0.0
    direction = X.rotation().matrix()[:, axis]
    if np.hypot(direction[0], direction[1]) < 0.3:  # standing up: any yaw
        return 0.0
    return float(np.arctan2(direction[1], direction[0]))


# One object of each family lying in the middle of the bin: (size, position z, rpy) as in scenes/families.yaml.
FAMILY_CASES = {
    "cube": ([0.04], 0.021, [0, 0, 30]),
    "rod": ([0.025, 0.10], 0.013, [0, 0, 60]),
    "can": ([0.025, 0.08], 0.041, [0, 0, 0]),
    "elongated_box": ([0.03, 0.05, 0.10], 0.016, [0, 90, 20]),
    "ball": ([0.025], 0.026, [0, 0, 0]),
    "tube": ([0.012, 0.12], 0.013, [90, 0, 0]),
}


@pytest.mark.parametrize("family", list(FAMILY_CASES))
def test_every_family_can_be_grasped(family):
    from picking.env import PickingEnv
    from picking.scenario import ListedObject, Objects, Scenario

    size, z, rpy = FAMILY_CASES[family]
    scenario = Scenario(name=family, objects=Objects(placement="listed", listed=[
        ListedObject(family=family, size=size, position=[0.01, -0.02, z], rpy_deg=rpy)]))
    env = PickingEnv(scenario)
    env.reset(0)
    (obj,) = env.station.active_objects()
    X = env.station.object_pose_in_bin(obj)
    x, y = X.translation()[:2]
    yaw = _long_axis_yaw(obj, X)
    for pitch in np.radians([0, 15, -15, 30, -30]):
        action = grasp_action(x, y, yaw=yaw, pitch=pitch, width=0.08)
        validation = env.validator.check(action, env.observation.heightmap)
        if validation.feasible:
            break
    assert validation.feasible, validation.reason
    outcome = env.executor.run(validation.plan, validation.joint_path[0])
    assert outcome.success and outcome.held == obj.body_name, outcome


def test_episode_is_deterministic(make_env):
    env = make_env("random")

    def run(seed):
        obs, _ = env.reset(seed)
        out = [obs.heightmap.copy()]
        for _ in range(2):
            obs, *_ = env.step(grasp_action(0.0, 0.0, width=0.08))
            out.append(obs.heightmap.copy())
        return out

    a, b = run(7), run(7)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_batch_check_agrees_with_the_exact_check_on_hand_collisions(make_env):
    env = make_env("scenes/cube_center.yaml")
    obs, _ = env.reset(0)
    # Along the +y wall with the hand's wide side across it: rejected by both checks.
    wall = grasp_action(0.0, 0.192, yaw=0.0)
    centre = grasp_action(0.0, 0.0, yaw=0.0)
    feasible = env.validator.batch_feasible(Primitive.GRASP, np.stack([wall.params, centre.params]),
                                            obs.heightmap, np.array([[wall.row, wall.col], [centre.row, centre.col]]))
    assert list(feasible) == [False, True]
    full = env.feasible_mask(Primitive.GRASP, np.tile(centre.params[:, None, None], (1, 60, 80)))
    assert full.shape == (60, 80) and 0.05 < full.mean() < 0.95


def test_the_batch_checks_coarse_first_pass_gives_the_one_pass_answer(make_env, monkeypatch):
    """Every COARSE_STEP-th point first, the rest for the candidates left clear: the same answer as all the
    points at once, on uniformly sampled grasps and shifts over a bin of objects and along its walls."""
    from picking import validation

    env = make_env("scenes/random.yaml")
    obs, _ = env.reset(3)
    rng = np.random.default_rng(0)
    for primitive in (Primitive.GRASP, Primitive.SHIFT):
        params = rng.uniform(-1, 1, size=(3000, A.ACTION_DIMS[primitive]))
        pixels = np.stack([rng.integers(0, 60, 3000), rng.integers(0, 80, 3000)], 1)
        coarse = env.validator.batch_feasible(primitive, params, obs.heightmap, pixels)
        monkeypatch.setattr(validation, "COARSE_MIN_CANDIDATES", 10**9)  # one pass over all the points
        one_pass = env.validator.batch_feasible(primitive, params, obs.heightmap, pixels)
        monkeypatch.setattr(validation, "COARSE_MIN_CANDIDATES", 64)
        assert 20 < coarse.sum() < 2980 and np.array_equal(coarse, one_pass)


def test_the_batch_checks_answer_for_a_candidate_does_not_depend_on_the_others(make_env):
    """Grasps of every opening checked together give, candidate by candidate, the answer each gets alone
    (the target is checked for all at once, the pre-pose per opening)."""
    env = make_env("scenes/random.yaml")
    obs, _ = env.reset(3)
    rng = np.random.default_rng(1)
    params = rng.uniform(-1, 1, size=(200, A.ACTION_DIMS[Primitive.GRASP]))
    pixels = np.stack([rng.integers(0, 60, 200), rng.integers(0, 80, 200)], 1)
    together = env.validator.batch_feasible(Primitive.GRASP, params, obs.heightmap, pixels)
    alone = [bool(env.validator.batch_feasible(Primitive.GRASP, a[None], obs.heightmap, w[None])[0])
             for a, w in zip(params, pixels)]
    assert 10 < together.sum() < 190 and list(together) == alone


def test_the_vectorized_rotations_are_the_matrix_products_number_for_number():
    """rotations() writes Rz Ry out: the same float64 numbers as the product of the four matrices, and the
    scalar gripper_rotation's rotation."""
    from picking.validation_geometry import rotations

    rng = np.random.default_rng(0)
    roll, pitch, yaw = (np.concatenate([rng.uniform(-np.pi, np.pi, 500), [0.0, np.pi / 2, -np.pi / 4]]) for _ in range(3))
    one, zero = np.ones_like(roll), np.zeros_like(roll)
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.stack([np.stack([cy, -sy, zero], -1), np.stack([sy, cy, zero], -1), np.stack([zero, zero, one], -1)], 1)
    ry = np.stack([np.stack([cp, zero, sp], -1), np.stack([zero, one, zero], -1), np.stack([-sp, zero, cp], -1)], 1)
    rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cr, -sr], -1), np.stack([zero, sr, cr], -1)], 1)
    R = rotations(roll, pitch, yaw)
    assert np.array_equal(R, rz @ ry @ rx @ np.diag([1.0, -1.0, -1.0]))
    assert np.allclose(R[7], A.gripper_rotation(roll[7], pitch[7], yaw[7]), atol=1e-15)


def test_an_action_carries_its_check_while_it_and_the_heightmap_are_the_same(make_env):
    """The env runs a policy's checked action without checking it again; any change means a new check."""
    env = make_env("scenes/cube_center.yaml")
    env.reset(0)
    heightmap = env.observation.heightmap
    told = []
    env.validator.listeners.append(lambda kind, **kw: told.append(kw["result"]) if kind == "exact" else None)
    try:
        action = grasp_action(0.0, 0.0)
        first = env.validator.check(action, heightmap)
        assert action.validation is first and first.feasible
        assert env.validator.check(action, heightmap) is first  # carried: not computed again, still told
        assert env.validator.check(action, heightmap.copy()) is not first  # another heightmap: checked again
        moved = grasp_action(0.0, 0.0)
        moved.validation = action.validation
        moved.params = moved.params.copy()
        moved.params[1] = 0.5  # another yaw with the old answer attached
        assert env.validator.check(moved, heightmap) is not first
        assert len(told) == 4
    finally:
        env.validator.listeners.pop()


def test_the_batch_check_with_the_half_turn_passes_what_the_exact_check_passes_turned(make_env):
    """batch_half_turn (ours): a rod along a wall, grasps drawn at its pixels as the stuck search draws them
    (leaning away from the wall). The plan's hand (camera on one side) meets the wall in most; turned half a
    turn about the tool axis some clear it. The batch check with ``half_turn`` passes every candidate the one
    without passes and more, and the exact check, which tries that turned branch too, accepts some of those
    the plain batch check dropped, on the turned branch."""
    from picking.policies.hybrid_sac.search import leaning_draws
    from picking.primitives import Action, plan

    env = make_env("scenes/rod_at_wall.yaml")
    obs, _ = env.reset(0)
    pixels = np.argwhere(obs.mask)
    rng = np.random.default_rng(0)
    where = pixels[rng.integers(len(pixels), size=1000)]
    params = leaning_draws(Primitive.GRASP, where, rng.uniform(-1, 1, size=(1000, 3)), rng)
    plain = env.validator.batch_feasible(Primitive.GRASP, params, obs.heightmap, where)
    turned = env.validator.batch_feasible(Primitive.GRASP, params, obs.heightmap, where, half_turn=True)
    assert np.all(turned >= plain) and turned.sum() > plain.sum()
    accepted = 0
    for k in np.flatnonzero(turned & ~plain):
        action = Action(Primitive.GRASP, int(where[k, 0]), int(where[k, 1]), params[k])
        result = env.validator.check(action, obs.heightmap)
        if result.feasible:
            accepted += 1
            own = plan(action, obs.heightmap, env.validator.X_W_bin).target.rotation().matrix()
            assert not np.allclose(result.plan.target.rotation().matrix(), own)  # the turned branch
    assert accepted >= 3


def _each_branch_whole(validator, poses, padded, flip):
    """The batch check of one yaw branch as it was before the shared points: every point of the hand turned
    by ``flip`` at the target, and with the fingers at the pre-pose, candidate by candidate."""
    from picking.primitives import approach_offsets

    R32, t_bin = poses.R.astype(np.float32), validator.X_W_bin.translation()
    body = validator._body_points.astype(np.float32) * flip
    clear = ~validator._any_hit(R32, poses.p_target - t_bin, body, padded)
    for k in np.flatnonzero(clear):
        fingers = validator.finger_points(float(np.round(poses.widths[k], 2))).astype(np.float32) * flip
        pre = poses.p_target[k:k + 1] + approach_offsets(poses.R[k:k + 1]) - t_bin
        clear[k] = not validator._any_hit(R32[k:k + 1], pre, np.vstack([body, fingers]), padded)[0]
    return clear


@pytest.mark.parametrize("scene", ["rod_at_wall", "random"])
def test_the_batch_checks_shared_points_answer_as_each_branch_tested_whole(make_env, scene):
    """The points the half turn maps onto themselves (housing, fingers) are tested once for both yaw
    branches, the camera on each: per candidate the answer of testing the plan's hand whole, or either
    branch whole with ``half_turn``."""
    from picking.validation_geometry import padded_height

    env = make_env(f"scenes/{scene}.yaml")
    v = env.validator
    assert 0 < len(v._own_points[0]) < len(v._body_points) and v._fingers_shared
    obs, _ = env.reset(0)
    rng = np.random.default_rng(2)
    pixels = np.argwhere(obs.mask)
    for primitive in (Primitive.GRASP, Primitive.SHIFT):
        where = np.vstack([pixels[rng.integers(len(pixels), size=600)], rng.integers((0, 0), (60, 80), (400, 2))])
        params = rng.uniform(-1, 1, size=(len(where), A.ACTION_DIMS[primitive]))
        poses = v.candidate_poses(primitive, params, obs.heightmap, where)
        padded = padded_height(obs.heightmap)
        plan_branch = _each_branch_whole(v, poses, padded, np.float32(1.0))
        turned_branch = _each_branch_whole(v, poses, padded, np.array([-1, -1, 1], np.float32))
        assert plan_branch.sum() > 20 and (turned_branch & ~plan_branch).sum() > 5  # both branches are tested
        assert np.array_equal(v.batch_feasible(primitive, params, obs.heightmap, where), plan_branch)
        assert np.array_equal(v.batch_feasible(primitive, params, obs.heightmap, where, half_turn=True),
                              plan_branch | turned_branch)
