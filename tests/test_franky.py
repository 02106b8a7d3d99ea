"""The franky backend (picking.hardware.franky): against a fake franky module for the safety rules (fast),
and a grasp and a shift through franky-sim's MuJoCo FR3 on 127.0.0.x, which speaks libfranka's own
protocol to the real franky (seconds of real time each)."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import types

import numpy as np
import pytest
from pydrake.all import RigidTransform

from picking.hardware.config import Franky, HardwareConfig
from picking.hardware.safety import OperatorAbort, OutsideWorkspace, SafetyStop
from picking.robot import READY_Q
from picking.scenario import load_scenario
from picking.typed_yaml import ConfigError


def _scenario(mode: str = "position", model: str = "fr3", **franky):
    scenario = load_scenario("scenes/cube_center.yaml")
    scenario.robot.model = model
    scenario.hardware = HardwareConfig(backend="franky", control_mode=mode,
                                       franky=Franky(**{"hostname": "fake", **franky}))
    return scenario


# --------------------------------------------------------------------------- a fake franky
class _Duration:
    def __init__(self, t):
        self.t = t

    def to_sec(self):
        return self.t


class _Affine:
    def __init__(self, matrix=None):
        self.matrix = np.eye(4) if matrix is None else np.asarray(matrix)


class _State:
    def __init__(self, q, t, force):
        self.q, self.dq, self.tau_J, self.tau_J_d = q.copy(), np.zeros(7), np.zeros(7), np.zeros(7)
        self.O_F_ext_hat_K = np.concatenate([force, np.zeros(3)])
        self.F_T_EE = _Affine(np.array([[0.7071068, 0.7071068, 0, 0], [-0.7071068, 0.7071068, 0, 0],
                                        [0, 0, 1, 0.1034], [0, 0, 0, 1]]))
        self.time, self.current_errors = _Duration(t), []


class _Motion:
    def __init__(self, **kwargs):
        self.kwargs, self.references, self.reactions = kwargs, [], []

    def set_reference(self, reference):
        self.references.append(reference)

    def add_reaction(self, reaction):
        self.reactions.append(reaction)


class _Reference:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Reaction:
    def __init__(self, condition, motion):
        self.condition, self.motion, self.callbacks = condition, motion, []

    def register_callback(self, callback):
        self.callbacks.append(callback)


class _Measure:
    """Enough of franky's Measure / Condition algebra to build the reaction's condition."""

    def __init__(self, text):
        self.text = text

    def __gt__(self, other):
        return _Measure(f"({self.text} > {other})")

    def __lt__(self, other):
        return _Measure(f"({self.text} < {other})")

    def __or__(self, other):
        return _Measure(f"{self.text} | {other.text}")


class FakeRobot:
    """Follows a joint reference exactly, one state per read; a test sets ``force``, ``frozen``, ``error``."""

    def __init__(self, hostname, realtime_config=None):
        self.hostname, self.realtime_config = hostname, realtime_config
        self.q, self.t = np.array(READY_Q, dtype=float), 0.0
        self.force, self.frozen, self.error = np.zeros(3), False, None
        self.has_errors, self.is_in_control = False, False
        self.moves, self.collision, self.relative_dynamics_factor = [], None, 1.0

    @property
    def state(self):
        if not self.frozen:
            self.t += 0.001
            if self.moves and isinstance(self.moves[-1], _Motion) and self.moves[-1].references:
                ref = self.moves[-1].references[-1]
                if "q" in ref.kwargs:
                    self.q = np.asarray(ref.kwargs["q"], dtype=float).copy()
        return _State(self.q, self.t, self.force)

    def set_collision_behavior(self, torques, forces):
        self.collision = (list(torques), list(forces))

    def move(self, motion, asynchronous=False):
        self.moves.append(motion)
        self.is_in_control = not isinstance(motion, FakeFranky.TorqueStopMotion)

    def join_motion(self):
        pass

    def poll_motion(self):
        if self.error:
            raise RuntimeError(self.error)
        return not self.is_in_control


class FakeGripper:
    def __init__(self, hostname):
        self.width, self.commands = 0.08, []

    def move_async(self, width, speed):
        self.commands.append(("move", width))
        self.width = width

    def grasp_async(self, width, speed, force, eps_in, eps_out):
        self.commands.append(("grasp", width, force))
        self.width = max(width, 0.03)  # closed on a 3 cm object


class FakeFranky(types.SimpleNamespace):
    class RealtimeConfig:
        Enforce, Ignore = "enforce", "ignore"

    class TorqueStopMotion:
        pass

    Robot, Gripper = FakeRobot, FakeGripper
    JointImpedanceTrackingMotion = CartesianImpedanceTrackingMotion = _Motion
    JointReference = CartesianReference = _Reference
    TorqueReaction, Affine, Twist, TwistAcceleration = _Reaction, _Affine, _Reference, _Reference
    Measure = types.SimpleNamespace(FORCE_X=_Measure("Fx"), FORCE_Y=_Measure("Fy"), FORCE_Z=_Measure("Fz"))


class _Clock:
    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep_until(self, t):
        self.t = max(self.t, t)


def _fake_station(mode="position", confirm=lambda q: True, **franky):
    from picking.hardware.franky import FrankyStation

    station = FrankyStation(_scenario(mode, **franky), clock=_Clock(), confirm=confirm, franky=FakeFranky())
    return station, station.robot, station.gripper


def test_franky_maps_our_limits_onto_its_own_and_starts_no_motion_before_the_first_cycle():
    from picking.station_interface import SimulatedStation, Station

    station, robot, _ = _fake_station(collision_torque=30.0, collision_force=60.0, contact_force=20.0)
    assert isinstance(station, Station) and not isinstance(station, SimulatedStation)
    assert robot.collision == ([30.0] * 7, [60.0] * 6)
    assert robot.relative_dynamics_factor == pytest.approx(0.2)
    assert robot.moves == [] and station.sent == {"arm": 0, "hand": 0}
    station.close()  # never moved: nothing to hold
    assert robot.moves == []


@pytest.mark.parametrize("mode", ["position", "impedance"])
def test_franky_tracks_the_diff_ik_reference_with_one_motion(mode):
    station, robot, _ = _fake_station(mode)
    X = station.tcp_pose()
    station.command(X_WT=RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, -0.02]))
    station.advance(0.5)
    tracking = [m for m in robot.moves if isinstance(m, _Motion)]
    assert len(tracking) == 1 and len(tracking[0].references) == station.sent["arm"] >= 40
    assert len(tracking[0].reactions) == 1 and "Fz" in tracking[0].reactions[0].condition.text
    if mode == "impedance":  # a Cartesian reference: franky's EE pose, as a 4x4 homogeneous matrix
        target = tracking[0].references[-1].args[0].matrix
        assert target.shape == (4, 4) and target[2, 3] < X.translation()[2]
    else:
        assert np.linalg.norm(station.tcp_pose().translation() - X.translation() - [0, 0, -0.02]) < 0.002


def test_a_pose_outside_the_workspace_is_refused_before_any_motion():
    station, robot, _ = _fake_station()
    with pytest.raises(OutsideWorkspace, match=r"hardware\.workspace"):
        station.command(X_WT=RigidTransform([2.0, 0.0, 0.3]))
    assert robot.moves == []


def test_the_force_reaction_holds_the_arm():
    station, robot, _ = _fake_station()
    station.advance(0.05)
    reaction = robot.moves[0].reactions[0]
    robot.force = np.array([0.0, 0.0, -45.0])
    reaction.callbacks[0](robot.state, None, None)  # franky calls it from its loop when the condition holds
    with pytest.raises(SafetyStop, match="contact_force"):
        station.advance(0.05)
    assert isinstance(robot.moves[-1], FakeFranky.TorqueStopMotion) and "contact_force" in station.held
    with pytest.raises(SafetyStop, match="held"):
        station.command(X_WT=station.tcp_pose())


def test_a_franky_error_and_a_frozen_state_hold_the_arm():
    station, robot, _ = _fake_station()
    station.advance(0.05)
    robot.is_in_control, robot.error = False, "cartesian_reflex: collision"
    with pytest.raises(SafetyStop, match="cartesian_reflex"):
        station.advance(0.05)
    station, robot, _ = _fake_station()
    station.advance(0.05)
    robot.frozen = True
    with pytest.raises(SafetyStop, match="status_timeout"):
        station.advance(0.2)
    assert isinstance(robot.moves[-1], FakeFranky.TorqueStopMotion)


def test_the_hand_opens_with_move_and_closes_with_a_grasp_at_the_scenes_force():
    station, _, gripper = _fake_station()
    station.command(width=0.0)
    station.advance(0.05)
    assert gripper.commands == [("grasp", 0.0, station.scenario.hand.grasp_force)]
    station.clock.t += 1.0  # the width is read again once GRIPPER_READ_PERIOD has passed
    assert station.output("hand.width_measured")[0] == pytest.approx(0.03)
    station.command(width=0.08)
    station.advance(0.05)
    assert gripper.commands[-1] == ("move", 0.08)


def test_the_first_motion_waits_for_the_operator():
    station, robot, _ = _fake_station(confirm=lambda q: False)
    with pytest.raises(OperatorAbort):
        station.advance(0.1)
    assert robot.moves == []


def test_franky_scene_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match=r"hardware\.franky\.hostname"):
        HardwareConfig(backend="franky").validate()
    with pytest.raises(ConfigError, match="contact_force"):
        Franky(hostname="x", contact_force=60.0, collision_force=50.0).validate()


def test_a_missing_franky_is_one_line(monkeypatch):
    from picking.hardware import franky as backend

    monkeypatch.setitem(sys.modules, "franky", None)
    with pytest.raises(RuntimeError, match=r"pip install -e '\.\[hardware\]'"):
        backend.import_franky()


# --------------------------------------------------------------------------- franky-sim
# franky-sim's FR3 stands 10 cm above its floor: nothing there for the hand to touch (no bin, no objects),
# as the joint states it reports do not depend on where its base stands.
SERVER = """
import sys
from franky_sim import SimulationServer
from franky_sim.mujoco_simulator import MujocoSimulator
host, q = sys.argv[1], [float(v) for v in sys.argv[2].split(",")]
with MujocoSimulator() as sim:
    sim.add_robot(initial_q=q, initial_hand_width=0.08, position=(0.0, 0.0, 0.1))
    with SimulationServer(sim, hostname_candidates=[host]) as server:
        print("serving", flush=True)
        server.run_forever(realtime=float(sys.argv[3]))
"""


# franky-sim steps 1 ms of simulated time whether or not franky's command for that step has come. At full
# speed on this machine franky answered a fraction of the steps, and its torque rate limit (libfranka's 1 N m
# per command) stretched in simulated time into a delay that set the fast lift oscillating (observed: the
# commanded torque ramping 0.39 N m per simulated ms). A real-time robot gets a command every step; here the
# simulator runs this many times slower than real time so that franky can answer each.
SIM_SLOWDOWN = 4.0


def _free_loopback() -> str:
    for last in range(2, 250):
        host = f"127.0.{os.getpid() % 250}.{last}"
        with socket.socket() as s:
            try:
                s.bind((host, 1337))
            except OSError:
                continue
            return host
    raise RuntimeError("no free 127.0.x.y with port 1337")


@contextlib.contextmanager
def _franky_sim(q0):
    pytest.importorskip("franky_sim", reason="franky-sim is not installed (pip install -e '.[test]')")
    host = _free_loopback()
    proc = subprocess.Popen([sys.executable, "-c", SERVER, host, ",".join(f"{v:.6f}" for v in q0), str(SIM_SLOWDOWN)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        assert "serving" in line, line + proc.stdout.read()
        yield host
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.mark.slow
@pytest.mark.parametrize("primitive", ["grasp", "shift"])
@pytest.mark.parametrize("mode", ["position", "impedance"])
def test_a_grasp_and_a_shift_through_franky_sim(mode, primitive):
    """franky-sim's FR3 (MuJoCo, no bin, no objects) driven by the real franky: the grasp and the shift our
    validator plans for the centred cube, each from its first posture, run end to end and the TCP follows
    the plan's poses."""
    import dataclasses

    import franky
    from test_hardware import _plans  # tests/ is on sys.path under pytest

    from picking.env import PickingEnv
    from picking.execution import Executor
    from picking.hardware.franky import FrankyStation

    scenario = _scenario(mode)
    plan, q_pre = _plans(PickingEnv(dataclasses.replace(scenario, hardware=None)))[primitive]  # the simulated FR3
    with _franky_sim(q_pre) as host:
        scenario.hardware.franky.hostname, scenario.hardware.franky.realtime = host, False
        scenario.hardware.status_timeout = 0.5  # franky-sim's Python loop stalls now and then on a busy CPU
        station = FrankyStation(scenario, confirm=lambda q: True, franky=franky)
        try:
            seen = []
            outcome = Executor(station, teleport=False, observer=lambda st: seen.append(st.tcp_pose().translation())).run(
                plan, q_pre)
            path = np.array(seen)
            # it reached the plan's lowest pose and, settled, its last one (the executor returns with the last
            # command; a fast lift lags it by centimetres, as in simulation)
            assert np.min(path[:, 2]) < plan.target.translation()[2] + 0.03, np.min(path[:, 2])
            station.advance(0.5)
            end = plan.end if primitive == "grasp" else plan.retreat
            assert np.linalg.norm(station.tcp_pose().translation() - end.translation()) < 0.01
            if primitive == "grasp":
                assert outcome.width < 0.01  # closed on nothing: franky-sim has no cube
            assert station.held is None and station.sent["hand"] >= 1
        finally:
            station.close()
        assert station.held == "session closed"


def test_the_recording_keeps_frankys_force_estimate_beside_the_joints(tmp_path):
    from picking.recording import entity_paths
    from picking.recording.session import SessionRecorder

    station, robot, _ = _fake_station()
    robot.force = np.array([1.0, -2.0, 3.0])
    path = tmp_path / "franky.rrd"
    recorder = SessionRecorder(path)
    for _ in range(3):
        station.advance(0.01)
        recorder.on_tick(station)
    recorder.flush_motion()
    recorder.close()
    paths = set(entity_paths(path))
    assert {"/robot/hand/external_force", "/robot/joints/torque_measured", "/world/robot/tcp_commanded"} <= paths
