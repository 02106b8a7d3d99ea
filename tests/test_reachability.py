"""The reachability map: built with the exact check's own arm test (the arm's links only in its collision
queries), looked up by nearest cell on both yaw branches, cached by a key of the cell's geometry, and only
ever used to skip exact checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from picking import action_space as A
from picking import reachability as R
from picking.action_space import Primitive
from picking.primitives import Action

TINY = R.ReachGrid(x=(-0.05, 0.05), y=(-0.08, 0.08), z=(0.05,), yaw=(-np.pi / 2, 0.0, np.pi / 2, np.pi),
                   grasp_pitch=(0.0,), shift_roll=(0.0,), shift_pitch=(0.0,))


@pytest.fixture(scope="module")
def env(make_env):
    return make_env("scenes/random.yaml", mode="train")


@pytest.fixture(scope="module")
def tiny(env):
    return R.build(env.validator, TINY, processes=1, progress=False)


def test_cells_are_the_exact_checks_arm_test(env, tiny):
    v = env.validator
    arm = R.arm_links_validator(type(v), v.scenario)  # its collision queries see the arm's links only
    for prim in Primitive:
        assert tiny.path[prim].shape == tiny.clear[prim].shape == TINY.shape(prim)
        for index in np.ndindex(*TINY.shape(prim)):
            ix, iy, iz, _, _, iw = index
            p = v.X_W_bin @ np.array([TINY.x[ix], TINY.y[iy], 0.0])
            p[2] = TINY.z[iz]
            plan = R.cell_plan(prim, 0.0, 0.0, TINY.yaw[iw], p, R.CELL_WIDTH[prim])
            legs = ("end",) if prim == Primitive.GRASP else ()
            assert tiny.path[prim][index] == isinstance(
                arm.arm_path(plan, legs, descent_samples=1, collisions=False), list)
            if tiny.path[prim][index]:
                assert tiny.clear[prim][index] == isinstance(arm.arm_path(plan, legs, descent_samples=1), list)
                q = arm.arm_path(plan, legs, descent_samples=1, collisions=False)[1]  # at the target
                assert tiny.q7[prim][index] == np.float32(q[6])
            else:
                assert np.isnan(tiny.q7[prim][index])
    # The hand can reach somewhere over the bin, and not everywhere with every yaw (the test can fail).
    assert tiny.path[Primitive.GRASP].any() and not tiny.path[Primitive.GRASP].all()


def test_lookup_takes_the_nearest_cell_of_either_branch():
    path = {p: np.zeros(TINY.shape(p), bool) for p in Primitive}
    clear = {p: np.zeros(TINY.shape(p), bool) for p in Primitive}
    path[Primitive.GRASP][1, 0, 0, 0, 0, 1] = True  # x = 0.05, y = -0.08, yaw = 0
    clear[Primitive.GRASP][1, 1, 0, 0, 0, 1] = True  # the cell beside it (y = 0.08) is clear: enough
    m = R.ReachabilityMap(TINY, path, clear, "k")
    p = np.array([[0.04, -0.07, 0.03]] * 3)
    yaw = np.array([0.2, np.pi - 0.1, np.pi / 2])  # near 0; near pi (the other branch); far from both
    lookup = lambda: np.logical_or(*[ok for ok, _ in m.branches(Primitive.GRASP, np.zeros(3), np.zeros(3), yaw, p)])
    out = lookup()
    assert out.tolist() == [True, True, False]
    clear[Primitive.GRASP][:] = False  # no clear cell near: rejected
    assert not lookup().any()


def test_joint_7_is_interpolated_between_cells_on_one_ik_branch():
    """q7 between the map's cells: multilinear in x, y, pitch and yaw where the surrounding cells agree (so a
    q7 linear over the grid comes back exactly), without cells on another IK branch or without a path, and
    from the nearest cell when those hold most of the weight."""
    grid = R.ReachGrid(x=(-0.1, 0.0, 0.1), y=(-0.1, 0.1), z=(0.05,), yaw=tuple(np.linspace(-np.pi, np.pi, 8, endpoint=False)),
                       grasp_pitch=(0.0, 0.4), shift_roll=(0.0,), shift_pitch=(0.0,))
    shape = grid.shape(Primitive.GRASP)
    ix, iy, _, _, ip, iw = np.meshgrid(*[np.arange(n) for n in shape], indexing="ij")
    linear = (0.5 * np.asarray(grid.x)[ix] + 0.3 * np.asarray(grid.y)[iy] + 0.2 * np.asarray(grid.grasp_pitch)[ip]
              + 0.1 * iw).astype(np.float32)
    ones = {p: np.ones(grid.shape(p), bool) for p in Primitive}
    q7 = {Primitive.GRASP: linear.copy(), Primitive.SHIFT: np.zeros(grid.shape(Primitive.SHIFT), np.float32)}
    m = R.ReachabilityMap(grid, ones, ones, "k", q7)
    step = 2 * np.pi / 8
    x, y, pitch, yaw = -0.07, 0.02, 0.1, grid.yaw[2] + 0.25 * step  # between cells on every axis
    expected = 0.5 * x + 0.3 * y + 0.2 * pitch + 0.1 * 2.25
    (ok, got), _ = m.branches(Primitive.GRASP, np.zeros(1), np.array([pitch]), np.array([yaw]),
                              np.array([[x, y, 0.05]]))
    assert ok[0] and got[0] == pytest.approx(expected, abs=1e-5)
    far = linear.copy()  # the lightest corner (x = 0, y = -0.1, pitch 0.4, yaw cell 3) on another branch
    far[1, 0, 0, 0, 1, 3] += 2.0
    m.q7[Primitive.GRASP] = far
    (_, other), _ = m.branches(Primitive.GRASP, np.zeros(1), np.array([pitch]), np.array([yaw]), np.array([[x, y, 0.05]]))
    assert abs(other[0] - expected) < 0.02  # left out: its weight shared among the others
    sparse = np.full_like(linear, np.nan)  # only the nearest cell and its yaw neighbour have a path
    sparse[0, 1, 0, 0, 0, 2:4] = linear[0, 1, 0, 0, 0, 2:4]
    m.q7[Primitive.GRASP] = sparse
    (_, near), _ = m.branches(Primitive.GRASP, np.zeros(1), np.array([pitch]), np.array([yaw]), np.array([[x, y, 0.05]]))
    assert near[0] == pytest.approx(linear[0, 1, 0, 0, 0, 2] + 0.25 * 0.1, abs=1e-5)  # interpolated in yaw alone


def test_key_follows_the_cell_geometry_and_the_grid(env):
    from picking.scenario import load_scenario
    from picking.validation import Validator

    key = R.cell_key(env.validator, TINY)
    assert key == R.cell_key(env.validator, TINY)
    assert key != R.cell_key(env.validator, dataclasses.replace(TINY, z=(0.06,)))
    scenario = load_scenario("scenes/random.yaml")
    camera = dataclasses.replace(scenario.camera, extrinsic=dataclasses.replace(
        scenario.camera.extrinsic, xyz=[0.075, 0.0, 0.04]))  # the camera (and its housing) 1 cm further out
    assert R.cell_key(Validator(dataclasses.replace(scenario, camera=camera)), TINY) != key


def test_built_once_then_loaded_from_the_cache(env, tiny, tmp_path, monkeypatch):
    monkeypatch.setenv("PICKING_CACHE", str(tmp_path))
    monkeypatch.setenv("PICKING_REACHABILITY", "on")
    monkeypatch.setattr(R, "SHIPPED_DIR", tmp_path / "none")
    monkeypatch.setattr(R, "build", lambda validator, grid, processes=None, progress=True: tiny)
    first = R.for_validator(env.validator, TINY, progress=False)
    assert (R.cache_dir() / f"{tiny.key}.npz").exists()

    def no_build(*args, **kwargs):
        raise AssertionError("rebuilt although cached")

    monkeypatch.setattr(R, "build", no_build)
    again = R.for_validator(env.validator, TINY, progress=False)
    for p in Primitive:
        assert np.array_equal(first.path[p], again.path[p]) and np.array_equal(first.clear[p], again.clear[p])


def test_switch_is_checked(env, monkeypatch):
    monkeypatch.setenv("PICKING_REACHABILITY", "maybe")
    with pytest.raises(ValueError, match="PICKING_REACHABILITY must be 'on' or 'off'"):
        R.for_validator(env.validator, TINY)


@pytest.mark.parametrize("scene", ["scenes/random.yaml", "scenes/close_to_wall.yaml", "scenes/train.yaml"])
def test_the_shipped_map_is_the_one_for_our_scenes(make_env, scene):
    """A change of the cell's geometry must come with a rebuilt map in models/ (else every fresh checkout
    builds it): ``picking-cli reachability`` rebuilds it."""
    validator = make_env(scene, mode="train").validator
    key = R.cell_key(validator, R.ReachGrid())
    assert R.load(R.SHIPPED_DIR / f"{key}.npz", R.ReachGrid(), key) is not None, key


def test_first_feasible_skips_what_the_map_rejects(env, tiny, monkeypatch):
    v = env.validator
    obs, _ = env.reset(1000)
    actions = [Action(Primitive.GRASP, 30, 40, A.normalize(Primitive.GRASP, np.array([0.0, yaw, 0.06])))
               for yaw in (0.0, 0.5, -0.5)]
    plain = next((a for a in actions if v.check(a, obs.heightmap).feasible), None)
    for a in actions:
        a.validation = None
    monkeypatch.setattr(type(v), "reachability", property(lambda self: None))
    assert v.first_feasible(actions, obs.heightmap) is plain  # no map: a loop of exact checks
    nowhere = {p: np.zeros_like(a) for p, a in tiny.path.items()}
    reject_all = R.ReachabilityMap(tiny.grid, nowhere, nowhere, "none")
    monkeypatch.setattr(type(v), "reachability", property(lambda self: reject_all))
    asked = []
    v.listeners.append(lambda kind, **kw: asked.append(kind))
    try:
        assert v.first_feasible(actions, obs.heightmap) is None
    finally:
        v.listeners.pop()
    assert "exact" not in asked


def _choices_without_and_with_the_map(env, policy_name: str):
    """(seed, observation, choice without the map, choice with the shipped map) on the first observations
    of seeds 1000-1003, the policy reset to the seed before each choice; the map stays set while the caller
    looks at them (``Validator.reachable`` answers with it)."""
    from pathlib import Path

    from picking.policies import make_policy

    if policy_name.endswith(".pt") and not Path(policy_name).exists():
        pytest.skip(f"{policy_name} is not shipped")
    v = env.validator
    key = R.cell_key(v, R.ReachGrid())
    shipped = R.load(R.SHIPPED_DIR / f"{key}.npz", R.ReachGrid(), key)
    assert shipped is not None
    policy = make_policy(policy_name, env, seed=0)
    for seed in range(1000, 1004):
        obs, _ = env.reset(seed)
        chosen = []
        for m in (None, shipped):
            v._reachability = m
            policy.reset(seed)
            chosen.append(policy.act(obs))
        yield seed, obs, *chosen
        del v._reachability


@pytest.mark.parametrize("policy_name", ["models/policies/default.pt", "heuristic"])
def test_the_map_changes_a_choice_only_by_its_own_false_reject(env, policy_name):
    """Golden: on seeded first observations, the choice with the shipped map is the choice without it,
    wherever the choice without it passes the exact check, except where the map rejects that very choice
    (a false reject: it skips candidates and nothing else), and that at most once in the four."""
    v = env.validator
    compared, changed = 0, 0
    for seed, obs, before, after in _choices_without_and_with_the_map(env, policy_name):
        if v.check(before, obs.heightmap).feasible:
            compared += 1
            same = (before.primitive, before.row, before.col) == (after.primitive, after.row, after.col) and \
                np.array_equal(before.params, after.params)
            if not same:
                changed += 1
                assert not v.reachable_actions([before], obs.heightmap)[0], seed  # the map skipped it
    assert compared >= 3 and changed <= 1


def test_with_the_map_the_baseline_still_chooses_what_can_run(env):
    """Golden for the Berscheid baseline, whose search gives a budget of exact checks in score order and skips
    the neighbours of a candidate that failed one: the map's rejections use none of that budget and skip no
    neighbours, so with the map the search reaches further, and its choice may differ from the one without
    the map (on seed 1001: a grasp one cell from it, scored 0.978 against 0.994). On seeded first
    observations, wherever the choice without the map passes the exact check, the choice with it does too,
    and is of the same primitive, or a grasp where without the map the grasp search ran out."""
    v = env.validator
    compared = 0
    for seed, obs, before, after in _choices_without_and_with_the_map(env, "models/policies/berscheid.pt"):
        if v.check(before, obs.heightmap).feasible:
            compared += 1
            assert v.check(after, obs.heightmap).feasible, seed
            assert after.primitive in (before.primitive, Primitive.GRASP), seed
    assert compared >= 3


def test_the_sixth_link_table_poses_the_link_as_the_arm_does(env):
    """Validator.reachable tests the sixth link's points at the map's joint-7 angle: the table of those points
    in the TCP frame must put them where the arm's own kinematics does, whatever the other joints."""
    from picking.cell import TCP_FRAME
    from picking.robot import READY_Q, solve_arm_ik
    from picking.validation_geometry import shape_points as _shape_points

    v = env.validator
    plant, context = v.plant, v.plant.CreateDefaultContext()
    tcp = plant.GetFrameByName(TCP_FRAME, v.models.hand)
    link6 = v._arm_joints[6].parent_body()
    inspector = v.scene_graph.model_inspector()
    pts = np.vstack([_shape_points(inspector.GetShape(g), inspector.GetPoseInFrame(g), spacing=0.01)
                     for g in plant.GetCollisionGeometriesForBody(link6)])
    checked = 0
    for yaw in np.linspace(-3.0, 3.0, 7):
        p = v.X_W_bin @ np.array([0.05, -0.1, 0.0])
        p[2] = 0.04
        q = solve_arm_ik(v.control_plant, TCP_FRAME, R.cell_plan(Primitive.GRASP, 0.0, 0.2, yaw, p, 0.05).target,
                         READY_Q, READY_Q, 0.05)
        if q is None:
            continue
        plant.SetPositions(context, v.models.arm, q)
        X_TL = tcp.CalcPoseInWorld(context).inverse() @ plant.EvalBodyPoseInWorld(context, link6)
        true = (X_TL.rotation().matrix() @ pts.T).T + X_TL.translation()
        k = np.clip(np.searchsorted(v._link6_q7, q[6]), 0, len(v._link6_q7) - 1)
        assert np.abs(v._link6_points[k] - true).max() < 0.004  # the table is 1 degree apart
        checked += 1
    assert checked >= 4


@pytest.mark.parametrize("kind", ["cylinder", "capsule"])
def test_shape_points_cover_sides_and_ends(kind):
    """The sixth link's points (a cylinder and a capsule) cover the whole surface, ends included: a wall's top
    edge meets the link's end or rim a few millimetres deep, between points 3 cm apart on the side only."""
    from pydrake.all import Capsule, Cylinder, RigidTransform

    from picking.validation_geometry import shape_points as _shape_points

    r, length, spacing = 0.05, 0.12, 0.01
    shape = Cylinder(r, length) if kind == "cylinder" else Capsule(r, length)
    pts = _shape_points(shape, RigidTransform(), spacing=spacing)
    rng = np.random.default_rng(0)
    u, t = rng.uniform(0, 1, 2000), rng.uniform(0, 2 * np.pi, 2000)
    if kind == "cylinder":  # a flat end: uniform over the disk
        rho, z = r * np.sqrt(u), np.full(2000, length / 2)
    else:  # a half sphere
        a = np.arcsin(u)
        rho, z = r * np.cos(a), length / 2 + r * np.sin(a)
    ends = np.stack([rho * np.cos(t), rho * np.sin(t), z], 1)
    gap = np.linalg.norm(ends[:, None] - pts[None], axis=-1).min(1)
    assert gap.max() < spacing
    radial = np.hypot(pts[:, 0], pts[:, 1])
    inside = (radial < r - 1e-9) & (np.abs(pts[:, 2]) < length / 2 - 1e-9)
    assert not inside.any()  # every point on the surface
