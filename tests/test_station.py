"""The station: reset spawns every object inside the source bin, deterministically, and the camera sees them."""

from __future__ import annotations

import numpy as np
import pytest

from picking.scenario import load_scenario
from picking.spawning import spawn_poses
from picking.station import make_station

PORTS_IN = {"arm.pose_commanded", "hand.width_commanded"}
PORTS_OUT = {"arm.position_measured", "arm.velocity_measured", "arm.position_commanded", "arm.torque_commanded",
             "hand.width_measured", "camera.rgb_image", "camera.depth_image", "camera.pose"}


@pytest.fixture(scope="module")
def stations():
    cache = {}

    def get(scene):
        if scene not in cache:
            cache[scene] = make_station(load_scenario(scene))
        return cache[scene]

    return get


def test_station_ports(stations):
    diagram = stations("random").diagram
    names_in = {diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())}
    names_out = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert names_in >= PORTS_IN and names_out >= PORTS_OUT


@pytest.mark.parametrize("scene", ["random", "close_to_wall", "unseen", "train_mix"])
def test_reset_puts_every_object_in_the_source_bin(stations, scene):
    station = stations(scene)
    lo, hi = station.scenario.objects.count
    for seed in range(10):
        stats = station.reset(seed)
        objects = station.active_objects()
        assert lo <= len(objects) <= hi, stats
        assert all(station.in_source_bin(o) for o in objects), (seed, stats)
        assert station.max_object_speed() < 0.05


def test_the_mixed_placement_draws_one_setting_per_episode(stations):
    """train_mix: an episode's objects all go along the walls (close_to_wall_share of the episodes) or all
    are dropped at random."""
    import dataclasses

    from picking.station import SOURCE_BIN_INNER

    station = stations("train_mix")
    spec = station.scenario.objects
    hx, hy = SOURCE_BIN_INNER[0] / 2, SOURCE_BIN_INNER[1] / 2
    objs = station.objects[:4]

    def at_walls(share, seed):
        station.scenario.objects = dataclasses.replace(spec, close_to_wall_share=share)
        try:
            poses = spawn_poses(station.scenario.objects, objs, np.random.default_rng(seed))
        finally:
            station.scenario.objects = spec
        gaps = [min(hx - abs(X.translation()[0]), hy - abs(X.translation()[1])) for X in poses]
        return all(g <= max(spec.wall_band, 0.08) for g in gaps), max(gaps)

    assert all(at_walls(1.0, seed)[0] for seed in range(10))
    assert max(at_walls(0.0, seed)[1] for seed in range(10)) > 0.09  # dropped anywhere, centres too
    kinds = [at_walls(0.5, seed)[0] for seed in range(40)]
    assert 8 <= sum(kinds) <= 32


def test_reset_is_deterministic_and_reuses_the_diagram(stations):
    station = stations("random")
    diagram = station.diagram

    def poses(seed):
        station.reset(seed)
        return {o.body_name: station.object_pose(o).GetAsMatrix4() for o in station.active_objects()}

    a, b, c = poses(3), poses(4), poses(3)
    assert station.diagram is diagram
    assert a.keys() == c.keys()
    for name in a:
        np.testing.assert_allclose(a[name], c[name], atol=1e-9)
    assert a.keys() != b.keys() or any(not np.allclose(a[k], b[k]) for k in a)


def test_camera_sees_the_objects(stations):
    station = stations("cube_center")
    station.reset(0)
    with_cube = station.capture()["depth"]
    for obj in station.objects:
        station.park(obj)
    empty = station.capture()["depth"]
    changed = np.abs(with_cube - empty) > 0.02  # the cube is 4 cm tall
    # The cube lies at the image centre (the camera looks straight down on the bin centre).
    h, w = changed.shape
    centre = changed[h // 2 - 5: h // 2 + 5, w // 2 - 5: w // 2 + 5]
    assert centre.all()
    # ... and nowhere else: its footprint (4 cm at ~0.5 m) is a small part of the image.
    assert 0.005 < changed.mean() < 0.05


def test_only_the_render_scene_renders_and_it_has_every_perception_geometry(stations):
    """The simulator's SceneGraph has no render engine (its pose updates run at every plant step); the
    cameras' SceneGraph has one and a copy of each perception geometry, posed where the plant's are."""
    from pydrake.all import Role

    station = stations("random")
    station.reset(0)
    render = station.render_scene.scene_graph
    sim_context = station.scene_graph.GetMyContextFromRoot(station.context)
    render_context = render.GetMyContextFromRoot(station.context)
    assert station.scene_graph.RendererCount() == 0 and render.RendererCount() == 1
    sim_ids = station.scene_graph.model_inspector().GetAllGeometryIds(Role.kPerception)
    render_ids = render.model_inspector().GetAllGeometryIds(Role.kPerception)
    assert len(render_ids) == len(sim_ids) > 10
    sim_query = station.scene_graph.get_query_output_port().Eval(sim_context)
    render_query = render.get_query_output_port().Eval(render_context)

    def keyed(inspector, ids):  # geometry names repeat across bodies (both fingers have a "pad")
        return {(inspector.GetName(inspector.GetFrameId(g)), inspector.GetName(g)): g for g in ids}

    sim, copy = keyed(station.scene_graph.model_inspector(), sim_ids), keyed(render.model_inspector(), render_ids)
    assert sim.keys() == copy.keys()
    for key, g in sim.items():
        X_sim, X_copy = sim_query.GetPoseInWorld(g), render_query.GetPoseInWorld(copy[key])
        assert np.abs(X_sim.GetAsMatrix4() - X_copy.GetAsMatrix4()).max() < 1e-6, key


def test_arm_holds_the_observation_pose(stations):
    station = stations("cube_center")
    station.reset(0)
    q0 = station.arm_positions()
    station.advance(0.5)
    np.testing.assert_allclose(station.arm_positions(), q0, atol=2e-3)


STATION_PORTS = ("X_W_source_bin", "X_W_place_bin", "command", "output", "advance", "time", "tcp_pose", "tcp_commanded",
                 "arm_positions", "capture", "intrinsics")


class PortsOnly:
    """A station seen through the interface only (picking.station_interface.Station): anything else raises."""

    def __init__(self, station):
        self._station = station

    def __getattr__(self, name):
        if name not in STATION_PORTS:
            raise AttributeError(f"{name} is not part of the station interface")
        return getattr(self._station, name)


def test_the_simulated_station_implements_the_interface(stations):
    from picking.station_interface import SimulatedStation, Station

    station = stations("scenes/cube_center.yaml")
    assert isinstance(station, Station) and isinstance(station, SimulatedStation)
    assert isinstance(PortsOnly(station), Station) and not isinstance(PortsOnly(station), SimulatedStation)
    # The measured TCP pose is forward kinematics of the measured joints; in simulation it is the plant's.
    truth = station.plant.GetFrameByName("tcp", station.models.hand).CalcPoseInWorld(station.plant_context)
    np.testing.assert_allclose(station.tcp_pose().GetAsMatrix4(), truth.GetAsMatrix4(), atol=1e-9)


def test_a_grasp_runs_through_the_station_interface_alone(make_env):
    """The executor needs only the ports: a validated grasp of the centred cube, executed on a station that
    offers nothing else, holds the cube (no teleport: the arm travels to the pre-pose)."""
    from picking import action_space as A
    from picking.action_space import Primitive
    from picking.execution import Executor
    from picking.primitives import Action

    env = make_env("scenes/cube_center.yaml")
    obs, _ = env.reset(0)
    r, c = A.xy_to_pixel(0.0, 0.0)
    action = Action(Primitive.GRASP, r, c, A.normalize(Primitive.GRASP, [0.0, 0.0, 0.07]))
    validation = env.validator.check(action, obs.heightmap)
    assert validation.feasible, validation.reason
    with pytest.raises(ValueError, match="teleport needs a simulated station"):
        Executor(PortsOnly(env.station), teleport=True)
    outcome = Executor(PortsOnly(env.station), teleport=False).run(validation.plan, validation.joint_path[0])
    assert outcome.success and outcome.held is None  # held: a simulation-only name
    assert env.station.object_pose(env.station.active_objects()[0]).translation()[2] > 0.15


def test_objects_at_rest_sleep_and_wake_for_the_hand_and_a_grasp_still_holds():
    """physics.object_sleep: settled objects are locked (out of the contact solver) until the robot comes
    near; a grasp of the centred cube then runs as it does without sleep, and the cube wakes for it."""
    import dataclasses

    from picking import action_space as A
    from picking.action_space import Primitive
    from picking.env import PickingEnv
    from picking.primitives import Action

    scenario = load_scenario("cube_center")
    scenario.physics = dataclasses.replace(scenario.physics, object_sleep=True)
    env = PickingEnv(scenario)
    env.reset(0)
    station = env.station
    (cube,) = station.active_objects()
    station.advance(0.3)
    assert cube.body_name in station.sleep.asleep and station.object_joint(cube).is_locked(station.plant_context)
    woken = []
    env.executor.observer = lambda st: woken.append(cube.body_name not in st.sleep.asleep)
    r, c = A.xy_to_pixel(0.0, 0.0)
    _, _, _, _, info = env.step(Action(Primitive.GRASP, r, c, A.normalize(Primitive.GRASP, [0.0, 0.0, 0.07])))
    assert info["feasible"] and info["success"], info["reason"]
    assert any(woken) and not woken[0]  # asleep while the hand was away, awake when it came near
