"""The rerun recording of a bin session: `picking-cli run` writes a valid .rrd (checked with the rerun
CLI's `rrd verify`) holding the entity tree that picking/recording/__init__.py documents, on both timelines; and
the pieces around it (shape conversion, atomic file writing, candidate logging, `picking-cli view` errors).

One short session (scenes/cube_center.yaml: one cube, heuristic policy, --teleport) is run once for the
module, about 10-20 s on 2 cores.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

EXPECTED_ENTITIES = [
    "/world",
    "/world/robot/panda_link3", "/world/robot/panda_link3/upper_arm_upper",  # capsule
    "/world/robot/panda_link1/joint2",  # cylinder
    "/world/robot/panda_hand/housing", "/world/robot/panda_leftfinger", "/world/robot/d415",
    "/world/cell/table/top", "/world/cell/source_bin/floor", "/world/cell/place_bin/wall_pos_x",
    "/world/objects/object_00_cube", "/world/objects/object_00_cube/visual",
    "/world/camera", "/world/camera/rgb", "/world/camera/depth", "/world/points",
    "/world/decision/target", "/world/decision/target/fingers", "/world/decision/plan",
    "/world/decision/rejected",
    "/heightmap/rgb", "/heightmap/height", "/heightmap/mask", "/heightmap/rgb/chosen", "/heightmap/rgb/plan",
    "/q/grasp", "/q/shift", "/q/grasp/chosen",
    "/log/actions",
    "/metrics/successes", "/metrics/clearance", "/metrics/q_chosen", "/metrics/hand_width",
    "/robot/joints/position_measured", "/robot/joints/position_commanded", "/robot/joints/torque_commanded",
    "/world/robot/tcp_commanded",
]


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.main", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """(summary, path, stdout) of one recorded 1-object session."""
    path = tmp_path_factory.mktemp("recording") / "session.rrd"
    result = _cli("run", "--scene", "scenes/cube_center.yaml", "--policy", "heuristic", "--seed", "0",
                  "--teleport", "--record", str(path), "--json")
    assert result.returncode == 0, result.stderr[-4000:]
    return json.loads(result.stdout), path, result.stderr


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_run_summary_and_lines(session):
    summary, path, log = session
    for key in ("objects", "cleared", "actions", "grasps", "successful_grasps", "shifts", "completed", "wall_s",
                "recording"):
        assert key in summary, key
    assert summary["objects"] == 1 and summary["recording"] == str(path)
    assert summary["actions"] >= 1 and summary["grasps"] + summary["shifts"] == summary["actions"]
    assert summary["completed"] == (summary["cleared"] == 1)
    assert summary["ended"] in log  # and the person watching is told why it ended
    assert summary["ended"].startswith("the source bin is empty" if summary["completed"] else "stopped")
    # One terminal line per action: index, primitive with parameters, Q, validation, outcome.
    lines = [line for line in log.splitlines() if re.match(r"^\[\s*\d+\]", line)]
    assert len(lines) == summary["actions"], log
    assert re.search(r"(grasp|shift) @\(\d+,\d+\) .*Q=.*validation: .*-> ", lines[0]), lines[0]
    # Written atomically: only the final file is left, no temporary part.
    assert path.is_file() and [p.name for p in path.parent.iterdir()] == [path.name]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_recording_verifies_and_has_the_entity_tree(session):
    from picking.recording import entity_paths, rerun_executable, verify_recording

    _, path, _ = session
    result = subprocess.run([rerun_executable(), "rrd", "verify", str(path)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert verify_recording(path)[0]
    paths = set(entity_paths(path))
    missing = [e for e in EXPECTED_ENTITIES if e not in paths]
    assert not missing, f"missing {missing}; have {sorted(paths)}"
    # Parked (unused) objects are not drawn; there is exactly the scene's one cube.
    assert [p for p in paths if re.fullmatch(r"/world/objects/[^/]+", p)] == ["/world/objects/object_00_cube"]
    stats = subprocess.run([rerun_executable(), "rrd", "stats", str(path)], capture_output=True, text=True,
                           timeout=120).stdout
    timelines = stats.split("Num chunks per index", 1)[1].split("Num chunks per component", 1)[0]
    assert "sim_time" in timelines and "decision" in timelines, timelines


def test_shapes_map_to_rerun_archetypes():
    import rerun as rr
    from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Mesh, Sphere

    from picking.recording import shape_archetype

    color = (10, 20, 30, 255)
    assert isinstance(shape_archetype(Box(0.1, 0.2, 0.3), color), rr.Boxes3D)
    assert isinstance(shape_archetype(Cylinder(0.05, 0.2), color), rr.Cylinders3D)
    capsule = shape_archetype(Capsule(0.05, 0.2), color)
    assert isinstance(capsule, rr.Capsules3D)
    # rerun's capsule starts at its origin: shifted by half its length to sit centred like Drake's.
    assert np.allclose(capsule.translations.as_arrow_array().to_pylist()[0], [0.0, 0.0, -0.1])
    assert isinstance(shape_archetype(Sphere(0.05), color), rr.Ellipsoids3D)
    assert isinstance(shape_archetype(Ellipsoid(0.1, 0.2, 0.3), color), rr.Ellipsoids3D)
    assert shape_archetype(Mesh("/nonexistent.obj"), color) is None


def test_file_appears_only_on_close(tmp_path):
    import rerun as rr

    from picking.recording import SessionRecorder, verify_recording

    path = tmp_path / "sub" / "r.rrd"
    recorder = SessionRecorder(path)
    recorder.log("log/actions", rr.TextLog("hello"), static=True)
    assert not path.exists()
    assert recorder.close() == path
    assert path.is_file() and sorted(p.name for p in path.parent.iterdir()) == ["r.rrd"]
    assert verify_recording(path)[0]
    with pytest.raises(ValueError):
        SessionRecorder(None)


def test_candidate_log_records_rejections_through_the_validators_listeners(make_env):
    from picking.action_space import Primitive
    from picking.primitives import Action
    from picking.recording import CandidateLog

    env = make_env("scenes/cube_center.yaml")
    obs, _ = env.reset(0)
    v = env.validator
    into_wall = Action(Primitive.GRASP, 30, 79, np.zeros(3))  # the hand's 20 cm side across the +y wall
    with CandidateLog(v) as log:
        assert v.listeners == [log._heard]
        v.check(into_wall, obs.heightmap)
        v.check(into_wall, obs.heightmap)  # answered from the cache: still heard
        ok = v.batch_feasible(Primitive.GRASP, np.zeros((2, 3)), obs.heightmap, np.array([[30, 40], [30, 79]]))
        v.batch_feasible(Primitive.GRASP, np.zeros((60 * 80, 3)), obs.heightmap)  # a whole map: counted only
    assert list(ok) == [True, False]
    assert [(r["row"], r["col"], r["stage"]) for r in log.rejected] == [(30, 79, "exact")] * 2 + [(30, 79, "batch")]
    assert "collide" in log.rejected[0]["reason"] or "hit" in log.rejected[0]["reason"]
    assert log.exact_checked == 2 and log.batch_checked == 2 + 60 * 80
    assert v.listeners == []  # nothing left listening after the decision


def test_view_rejects_missing_and_invalid_files(tmp_path, capsys):
    from cli.main import main

    assert main(["view", str(tmp_path / "missing.rrd")]) == 2
    assert "no such file" in capsys.readouterr().err
    bogus = tmp_path / "bogus.rrd"
    bogus.write_bytes(b"this is not a recording")
    assert main(["view", str(bogus)]) == 2
    assert "not a valid rerun recording" in capsys.readouterr().err


@pytest.mark.timeout(300)
def test_q_maps_of_a_learned_policy_are_recorded(make_env, tmp_path):
    """The Q-map branch (a learned policy's maps, infeasible pixels at -inf), without running a policy."""
    from picking.action_space import HEIGHTMAP_SHAPE, Primitive
    from picking.primitives import Action
    from picking.recording import SessionRecorder, entity_paths, verify_recording

    env = make_env("scenes/cube_center.yaml", mode="session", teleport=True)
    obs, info = env.reset(0)
    q_grasp = np.linspace(0.0, 1.0, HEIGHTMAP_SHAPE[0] * HEIGHTMAP_SHAPE[1]).reshape(HEIGHTMAP_SHAPE)
    q_grasp[:10] = -np.inf
    q_shift = np.full(HEIGHTMAP_SHAPE, -np.inf)  # no feasible shift at all
    action = Action(Primitive.GRASP, 59, 79, np.zeros(3), q_value=1.0, source="actor")
    path = tmp_path / "q.rrd"
    with SessionRecorder(path) as recorder:
        logged = []  # (decision index or None, entity, archetype) of every row
        decision = [None]
        log, set_time = recorder.log, recorder.stream.set_time

        def spy_time(timeline, **kw):
            if timeline == "decision":
                decision[0] = kw["sequence"]
            set_time(timeline, **kw)

        def spy_log(entity, *archetypes, **kw):
            logged.extend((decision[0], entity, a) for a in archetypes)
            log(entity, *archetypes, **kw)

        recorder.log, recorder.stream.set_time = spy_log, spy_time
        recorder.stream.reset_time = lambda reset=recorder.stream.reset_time: (decision.__setitem__(0, None),
                                                                                 reset())
        recorder.attach(env.station)
        recorder.begin_session(env, info, policy="fake")
        recorder.log_decision(0, obs, action, q_maps={Primitive.GRASP: q_grasp, Primitive.SHIFT: q_shift})
        recorder.log_outcome(0, action, {"feasible": False, "reason": "target: out of reach", "plan": None,
                                         "objects_left": 1, "successful_grasps": 0})
        recorder.end_session({"clearance": 0.0})
    assert verify_recording(path)[0]
    paths = set(entity_paths(path))
    assert {"/q/grasp", "/q/grasp/chosen", "/q/grasp/best", "/q/shift", "/metrics/q_chosen", "/q/grasp/scale",
            "/q/grasp/scale/labels", "/heightmap/height/scale", "/world/camera/depth/scale/labels"} <= paths

    def labels(entity):
        (archetype,) = [a for _, e, a in logged if e == entity]
        return [str(t) for t in archetype.labels.as_arrow_array().to_pylist()]

    # The Q-maps' scale spans their finite values, left to right; the height's its own range.
    lo = q_grasp[np.isfinite(q_grasp)].min()
    assert labels("q/grasp/scale/labels") == [f"{lo + f * (1 - lo):.3g}" for f in (0.1, 0.5, 0.9)]
    height = obs.heightmap[3]
    middle = (height.min() + height.max()) / 2
    assert labels("heightmap/height/scale/labels")[1] == f"{middle:.3f} m"
    # The decision timeline: the decision's rows at 0, the session's end (and the cell as it ended) at 1.
    ends = [d for d, e, a in logged if e == "log/actions" and "session ended" in str(a.text.as_arrow_array())]
    assert ends == [1]
    assert {d for d, e, _ in logged if e == "q/grasp"} == {0}


def test_an_episode_says_why_it_ended():
    """The one tally (picking.episode) that the env, the real cell's session, evaluation and picking-cli run
    share: its stopping rules and the line a session ends with."""
    from picking.episode import EpisodeTally
    from picking.scenario import load_scenario

    episode = load_scenario("random").episode
    limit, per_object = episode.max_consecutive_failures, episode.max_actions_per_object
    emptied = EpisodeTally.for_scene(0, 2, episode)
    assert not emptied.record("grasp", True) and not emptied.terminated
    emptied.record("shift", False, effective=True)
    emptied.record("grasp", True)
    assert emptied.terminated and emptied.truncated_reason is None
    assert emptied.why_it_ended() == "the source bin is empty after 3 actions"
    failing = EpisodeTally.for_scene(0, 2, episode)
    for _ in range(limit):
        assert failing.record("grasp", False)  # a refused grasp: attempted, did not hold
    assert (failing.truncated_reason, failing.grasps) == ("consecutive_failures", limit)
    assert f"{limit} failed actions in a row" in failing.why_it_ended()
    capped = EpisodeTally.for_scene(0, 1, episode)
    for _ in range(per_object):
        capped.record("shift", False, effective=True)
    assert capped.truncated_reason == "action_cap"
    assert capped.why_it_ended() == (f"stopped at the action cap, {per_object} actions ({per_object} per object); "
                                     "1 objects left")
    short = EpisodeTally.for_scene(0, 3, episode)
    short.record("grasp", True)
    assert short.why_it_ended(max_actions=1) == "stopped after 1 actions (--max-actions); 2 objects left"


def test_colour_scale_runs_from_low_to_high_in_the_maps_own_colours():
    from picking.recording.geometry import colorize, colour_scale, value_range

    bar, labels = colour_scale(0.0, 2.0, width=80, height=60, unit=" m")
    xy = np.array(bar.positions.as_arrow_array().to_pylist())
    assert np.all(np.diff(xy[:, 0]) > 0) and np.all(xy[:, 1] > 60)  # left to right, under the image
    packed = np.array(bar.colors.as_arrow_array().to_pylist(), dtype=np.uint32)
    rgb = np.stack([(packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255], axis=1)
    assert np.array_equal(rgb, colorize((xy[:, 0] / 80 * 2.0)[None, :], 0.0, 2.0)[0])  # the map's colours
    assert [str(t) for t in labels.labels.as_arrow_array().to_pylist()] == ["0.200 m", "1.000 m", "1.800 m"]
    assert value_range(np.array([np.nan, -np.inf])) == (0.0, 1.0)  # nothing finite: a unit range
    assert value_range(np.array([0.3, 0.3])) == (0.3, 0.3 + 1e-3)  # never an empty interval
    assert value_range(np.array([0.0, 0.4, 0.7]), np.array([False, True, True])) == (0.4, 0.7)
