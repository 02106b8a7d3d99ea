"""`picking-cli run --scene FILE_WITH_HARDWARE`: the real-cell session, with the robot played by Drake's
robot-side systems (picking.hardware.robot_side) and the D415 by a pyrealsense2 software device that shows
what the robot side's camera renders. Only the station factory is replaced; the CLI is the real one."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pyrealsense2", exc_type=ImportError)

from test_realsense import SoftwareD415  # tests/ is on sys.path under pytest

SCENE = """# cube_center on the real cell (tests)
name: cube_center_hardware
objects:
  placement: listed
  listed:
    - {family: cube, size: [0.04], position: [0.0, 0.0, 0.021], rpy_deg: [0, 0, 0]}
hardware:
  lcm_url: "memq://"
  confirm_first_motion: false
"""


class RenderedD415(SoftwareD415):
    """Each frame is what the simulated wrist camera of the robot side sees now."""

    def __init__(self, robot):
        from picking.perception import Intrinsics

        super().__init__(Intrinsics.from_depth_camera(robot.depth_camera))
        self.robot = robot

    def wait_for_frames(self, timeout_ms: int):
        frame = self.robot.capture()
        self.show(frame["rgb"], frame["depth"])
        return super().wait_for_frames(timeout_ms)


@pytest.fixture
def cell(monkeypatch, tmp_path):
    """Replaces the hardware station factory by one on the simulated robot side; yields what it built."""
    from pydrake.lcm import DrakeLcm

    import picking.hardware.station as hw_station
    from picking.hardware.realsense import RealSenseCamera
    from picking.hardware.robot_side import LcmRobotStation, RobotClock

    built = {}

    def make(scenario, record_camera=None, **_):
        lcm = DrakeLcm("memq://")
        robot = LcmRobotStation(scenario, lcm)
        robot.reset(0)
        camera = RealSenseCamera(scenario, source=RenderedD415(robot), record_to=record_camera)
        station = hw_station.HardwareStation(scenario, lcm=lcm, clock=RobotClock(robot), camera=camera)
        built.update(robot=robot, station=station)
        return station

    monkeypatch.setattr(hw_station, "make_hardware_station", make)
    scene = tmp_path / "hardware_scene.yaml"
    scene.write_text(SCENE)
    built["scene"] = str(scene)
    return built


def _run(*args) -> int:
    from cli.main import main

    return main(["run", "--policy", "heuristic", "--json", *args])


def test_a_dry_run_decides_and_records_without_commanding_motion(cell, tmp_path, capsys):
    from picking.recording import entity_paths, verify_recording

    record = tmp_path / "dry.rrd"
    reference = tmp_path / "reference.npy"
    rc = _run("--scene", cell["scene"], "--dry-run", "--record", str(record), "--save-reference", str(reference))
    out = capsys.readouterr()
    assert rc == 0, out.err
    summary = json.loads(out.out)
    # the one decision counts as everywhere (picking.episode): an action, and a grasp if it was one, that held nothing
    assert summary["actions"] == 1 and summary["grasps"] + summary["shifts"] == 1 and summary["objects"] == 1
    assert summary["successful_grasps"] == 0
    assert "dry run" in out.err and "not executed (dry run" in out.err
    assert cell["station"].sent == {"arm": 0, "hand": 0}  # not one message to the arm or the hand
    assert np.load(reference).shape == (4, 60, 80)
    assert verify_recording(record)[0]
    assert {"/world/decision/plan", "/heightmap/height", "/world/camera/depth"} <= set(entity_paths(record))


def _answering(monkeypatch, answers):
    questions, answers = [], iter(answers)
    monkeypatch.setattr("builtins.input", lambda q: questions.append(q) or next(answers))
    return questions


def test_step_asks_before_each_action(cell, monkeypatch, capsys, tmp_path):
    from picking.recording import entity_paths

    questions = _answering(monkeypatch, ["n", "y"])
    record, frames = tmp_path / "step.rrd", tmp_path / "frames"
    rc = _run("--scene", cell["scene"], "--step", "--record", str(record), "--record-camera", str(frames))
    out = capsys.readouterr()
    assert rc == 0, out.err
    summary = json.loads(out.out)
    assert len(questions) == 2 and all(q.startswith("execute ") for q in questions)
    assert "not executed (skipped by the operator)" in out.err  # the "n"
    assert summary["actions"] == 2 and summary["successful_grasps"] == 1 and summary["cleared"] == 1  # the "y"
    robot, station = cell["robot"], cell["station"]
    assert not robot.in_source_bin(robot.active_objects()[0])  # the cube went to the place bin, on the robot side
    assert station.held == "session closed"  # and the session ended with a hold
    # The real cell's recording: joints measured and commanded, torques commanded and measured, the commanded TCP.
    assert {"/robot/joints/position_measured", "/robot/joints/position_commanded", "/robot/joints/torque_commanded",
            "/robot/joints/torque_measured", "/world/robot/tcp_commanded", "/world/robot/tcp"} <= set(entity_paths(record))
    captured = sorted(frames.glob("frame_*.npz"))  # every capture of the session, for a replay
    assert len(captured) == 2  # one per decision
    with np.load(captured[0], allow_pickle=False) as data:
        assert data["z16"].shape == data["rgb"].shape[:2]


def test_the_operator_can_end_a_step_session(cell, monkeypatch, capsys, tmp_path):
    from picking.recording import entity_paths

    _answering(monkeypatch, ["q"])
    record = tmp_path / "ended.rrd"
    rc = _run("--scene", cell["scene"], "--step", "--record", str(record))
    out = capsys.readouterr()
    assert rc == 3, out.err
    assert "StopSession" in json.loads(out.out)["stopped"]
    assert "/log/safety" in set(entity_paths(record))  # the stop, in the recording's log
    robot = cell["robot"]
    assert robot.in_source_bin(robot.active_objects()[0])


def test_hardware_options_need_a_hardware_scene(capsys):
    assert _run("--scene", "scenes/cube_center.yaml", "--dry-run", "--no-record") == 2
    assert "need a scene with a hardware: section" in capsys.readouterr().err


def test_a_missing_system_library_is_one_line_naming_the_package(tmp_path, monkeypatch, capsys):
    """pyrealsense2's wheel without the system's libusb: run says so in one line, with the package to install."""
    import builtins

    real_import = builtins.__import__

    def no_libusb(name, *args, **kwargs):
        if name == "pyrealsense2":
            raise ImportError("libusb-1.0.so.0: cannot open shared object file: No such file or directory")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_libusb)
    scene = tmp_path / "hardware_scene.yaml"
    scene.write_text(SCENE)
    assert _run("--scene", str(scene), "--dry-run", "--no-record") == 3
    last = capsys.readouterr().err.strip().splitlines()[-1]  # after the run's notes: one line, no traceback
    assert last.startswith("picking-cli run: cannot start the real cell") and "apt-get install libusb-1.0-0" in last


CALIBRATION_SCENE = """# the calibration cell as a real one (tests): the board on the bin's floor, the D415 at 1280 x 720
name: calibration_hardware
objects:
  count: [1, 1]
camera:
  width: 1280
  height: 720
board:
  enabled: true
hardware:
  lcm_url: "memq://"
  confirm_first_motion: false
"""


def test_calibrate_drives_the_real_cell_and_the_offline_solve_matches_it(cell, tmp_path, capsys):
    """picking-cli calibrate on a hardware scene: the arm (the robot side over LCM) moves to each view, the
    D415 (a software device showing the robot side's render) takes the images, the samples are kept; the
    offline solve of those samples lands within 0.5 mm of the live one."""
    from cli.main import main

    scene, samples = tmp_path / "calibration_hardware.yaml", tmp_path / "samples"
    scene.write_text(CALIBRATION_SCENE)
    assert main(["calibrate", "--scene", str(scene), "--poses", "4", "--save-samples", str(samples), "--json"]) == 0
    live = json.loads(capsys.readouterr().out)
    assert live["cell"] == "real" and live["poses"] == 4
    station = cell["station"]
    assert station.sent["arm"] > 100 and station.held == "session closed"  # it moved, and ended held
    assert live["error_vs_scene_mm"] < 5.0  # the robot side renders with the scene's extrinsic
    assert main(["calibrate", "--scene", str(scene), "--from-samples", str(samples), "--json"]) == 0
    offline = json.loads(capsys.readouterr().out)
    gap = np.linalg.norm(np.subtract(live["extrinsic"]["xyz"], offline["extrinsic"]["xyz"]))
    assert gap < 0.5e-3, (live["extrinsic"], offline["extrinsic"])
