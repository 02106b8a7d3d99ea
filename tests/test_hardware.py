"""The hardware station against Drake's own robot-side systems (picking.hardware.robot_side): the Panda
played by PandaCommandReceiver + PandaStatusSender and the hand by the WSG receiver/sender on our simulated
cell, over one in-process LCM (memq://, no network). No robot needed; each test takes seconds."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pydrake.all import RigidTransform
from pydrake.lcm import DrakeLcm

from picking.hardware.config import HardwareConfig
from picking.hardware.robot_side import LcmRobotStation, RobotClock
from picking.hardware.safety import OperatorAbort, OutsideWorkspace, SafetyStop
from picking.hardware.station import HardwareStation
from picking.scenario import load_scenario

# In impedance mode (our controller, its torques over LCM) the TCP path through the hardware station stays
# within this of the simulation station's, tick by tick (observed: 3.7 mm grasp, 4.7 mm shift; one plant
# step of link latency).
PATH_TOLERANCE = 0.006  # m
# Position mode is another controller: the driver's stiff joint loop follows the diff-IK reference, where the
# simulation's impedance lags it by up to ~4.5 cm in the fast lift; the paths differ by that much (observed
# 41 mm grasp, 36 mm shift), so the bound only catches gross errors and the outcome must match.
POSITION_PATH_TOLERANCE = 0.05  # m


def _scenario(mode: str = "position", **hw):
    scenario = load_scenario("scenes/cube_center.yaml")
    scenario.hardware = HardwareConfig(lcm_url="memq://", control_mode=mode, **hw)
    return scenario


def _cell(mode: str = "position", confirm=lambda question: True, **hw):
    scenario = _scenario(mode, **hw)
    lcm = DrakeLcm("memq://")
    robot = LcmRobotStation(scenario, lcm)
    robot.reset(0)
    clock = RobotClock(robot)
    station = HardwareStation(scenario, lcm=lcm, clock=clock, confirm=confirm)
    messages = {"arm": [], "hand": []}
    lcm.Subscribe(scenario.hardware.channels.arm_command, messages["arm"].append)
    lcm.Subscribe(scenario.hardware.channels.hand_command, messages["hand"].append)
    return robot, clock, station, messages


def _plans(env):
    """A grasp of the centred cube and a shift of it, validated on the simulation's first observation."""
    from picking import action_space as A
    from picking.action_space import Primitive
    from picking.primitives import Action

    obs, _ = env.reset(0)
    r, c = A.xy_to_pixel(0.0, 0.0)
    out = {}
    grasp = [0.0, 0.0, 0.07]
    shift = [0.0, 0.0, 0.0, 0.05, np.pi / 2]  # push 5 cm towards +y
    for name, action in (("grasp", Action(Primitive.GRASP, r, c, A.normalize(Primitive.GRASP, grasp))),
                         ("shift", Action(Primitive.SHIFT, r, c, A.normalize(Primitive.SHIFT, shift)))):
        validation = env.validator.check(action, obs.heightmap)
        assert validation.feasible, (name, validation.reason)
        out[name] = (validation.plan, validation.joint_path[0])
    return out


def _run(station, plan, q_pre):
    from picking.execution import Executor

    path = []
    outcome = Executor(station, teleport=False, observer=lambda st: path.append(st.tcp_pose().translation())).run(
        plan, q_pre)
    return outcome, np.array(path)


@pytest.mark.parametrize("mode", ["impedance", "position"])
@pytest.mark.parametrize("primitive", ["grasp", "shift"])
def test_the_hardware_station_follows_the_simulated_path(make_env, mode, primitive):
    env = make_env("scenes/cube_center.yaml")
    plan, q_pre = _plans(env)[primitive]
    sim_outcome, sim_path = _run(env.station, plan, q_pre)
    robot, _, station, messages = _cell(mode)
    hw_outcome, hw_path = _run(station, plan, q_pre)
    n = min(len(hw_path), len(sim_path))
    error = np.linalg.norm(hw_path[:n] - sim_path[:n], axis=1)
    print(f"{primitive} {mode}: {len(hw_path)} vs {len(sim_path)} ticks, max TCP path error "
          f"{1e3 * error.max():.2f} mm, final {1e3 * np.linalg.norm(hw_path[-1] - sim_path[-1]):.2f} mm")
    if mode == "impedance":
        assert len(hw_path) == len(sim_path) and error.max() < PATH_TOLERANCE
    else:
        assert abs(len(hw_path) - len(sim_path)) <= 10 and error.max() < POSITION_PATH_TOLERANCE
    assert hw_outcome.success == sim_outcome.success
    assert len(messages["arm"]) == station.sent["arm"] >= len(hw_path)  # one message per command cycle
    # One control mode per message, stamped with the wall clock (the driver's expiry check), not station time.
    from drake import lcmt_panda_command, lcmt_panda_status, lcmt_schunk_wsg_command

    last = lcmt_panda_command.decode(messages["arm"][-1])
    if mode == "position":
        assert last.control_mode_expected == lcmt_panda_status.CONTROL_MODE_POSITION
        assert (last.num_joint_position, last.num_joint_velocity, last.num_joint_torque) == (7, 0, 0)
    else:
        assert last.control_mode_expected == lcmt_panda_status.CONTROL_MODE_TORQUE
        assert (last.num_joint_position, last.num_joint_velocity, last.num_joint_torque) == (0, 0, 7)
    assert abs(last.utime / 1e6 - time.time()) < 60.0
    cube = robot.active_objects()[0]
    if primitive == "grasp":
        assert hw_outcome.success and robot.object_pose(cube).translation()[2] > 0.15  # lifted on the robot side
        # Open to the plan's width, then close: only changes are sent, in mm and N.
        hand = [lcmt_schunk_wsg_command.decode(m) for m in messages["hand"]]
        assert [round(h.target_position_mm, 3) for h in hand] == [round(1e3 * plan.width, 3), 0.0]
        assert all(h.force == robot.scenario.hand.grasp_force for h in hand)


def test_stale_status_holds_the_arm():
    robot, clock, station, _messages = _cell("position", status_timeout=0.03)
    X = station.tcp_pose()
    station.command(X_WT=RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, -0.05]))
    station.advance(0.1)
    robot.mute_status = True  # the link dies
    t_mute = clock.now()
    with pytest.raises(SafetyStop, match=r"status is .* ms old"):
        station.advance(0.2)
    assert station.held is not None and clock.now() - t_mute < 0.03 + 0.02  # within a cycle of the timeout
    q_held = station.arm_positions()  # the newest measurement
    np.testing.assert_allclose(station.output("arm.position_commanded"), q_held)  # the hold
    clock.sleep_until(clock.now() + 0.02)  # the robot side receives it
    np.testing.assert_allclose(robot.output("arm.position_commanded"), q_held)
    sent = station.sent["arm"]
    with pytest.raises(SafetyStop):
        station.command(X_WT=X)
    with pytest.raises(SafetyStop):
        station.advance(0.05)
    assert station.sent["arm"] == sent


def test_a_pose_outside_the_workspace_is_refused_before_anything_is_sent():
    _robot, _, station, messages = _cell("position")
    X = station.tcp_pose()
    low = RigidTransform(X.rotation(), [X.translation()[0], X.translation()[1], -0.02])  # below the bin floor
    with pytest.raises(OutsideWorkspace, match="outside the workspace"):
        station.command(X_WT=low, width=0.0)
    assert messages == {"arm": [], "hand": []} and station.sent == {"arm": 0, "hand": 0}
    station.advance(0.05)  # the refused pose never became the command: the arm stays where it is
    np.testing.assert_allclose(station.tcp_pose().translation(), X.translation(), atol=2e-3)


def test_each_cycle_drains_the_queue_and_uses_the_newest_status():
    robot, clock, station, _messages = _cell("position")
    X = station.tcp_pose()
    station.command(X_WT=RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, -0.1]))
    station.advance(0.1)
    clock.sleep_until(clock.now() + 0.05)  # the robot moves on and publishes ten statuses the host has not read
    q_now = robot.arm_positions()
    assert np.linalg.norm(station.arm_positions() - q_now) > 1e-4  # the host is behind
    station.advance(0.01)  # one cycle: it drains all ten first
    np.testing.assert_allclose(station.arm_positions(), q_now, atol=1e-12)


def test_a_joint_torque_over_its_limit_holds_the_arm():
    limits = [87.0, 5.0, 87.0, 87.0, 12.0, 12.0, 12.0]  # joint 2 carries ~15 N m of gravity at this posture
    _robot, _, station, _messages = _cell("position", joint_torque_limits=limits)
    with pytest.raises(SafetyStop, match="joint 2 torque"):
        station.advance(0.05)
    assert station.sent["arm"] == 1  # the hold, and nothing before it


def test_the_reference_keeps_the_speed_limit():
    """A 10 cm jump of the commanded pose: diff IK moves the reference at most max_speed, so the arm gets
    there in about distance / speed and never trips the measured-speed check."""
    _robot, _, station, _messages = _cell("position", max_speed=0.1)
    X = station.tcp_pose()
    target = X.translation() + [0.0, 0.0, -0.1]
    station.command(X_WT=RigidTransform(X.rotation(), target))
    heights = []
    for _ in range(150):
        station.advance(0.01)
        heights.append(station.tcp_pose().translation()[2])
    speeds = np.abs(np.diff(heights)) / 0.01
    assert station.held is None and speeds.max() < 1.5 * 0.1
    assert 0.8 < np.argmax(np.abs(np.array(heights) - target[2]) < 0.005) * 0.01 < 1.5  # ~1 s for 10 cm


def test_ctrl_c_in_a_cycle_ends_in_a_hold():
    _robot, clock, station, _messages = _cell("position")
    X = station.tcp_pose()
    station.command(X_WT=RigidTransform(X.rotation(), X.translation() + [0.1, 0.0, 0.0]))
    clock.fail_at = clock.now() + 0.1
    with pytest.raises(KeyboardInterrupt):
        station.advance(0.5)
    assert station.held == "KeyboardInterrupt during a command cycle"
    np.testing.assert_allclose(station.output("arm.position_commanded"), station.arm_positions())


def test_the_first_motion_waits_for_the_operator():
    questions = []
    _robot, _, station, messages = _cell("position", confirm=lambda q: questions.append(q) or False,
                                        confirm_first_motion=True)
    with pytest.raises(OperatorAbort):
        station.advance(0.05)
    assert questions and "cell clear" in questions[0] and messages["arm"] == []


def test_the_hardware_station_implements_the_interface():
    from picking.station_interface import SimulatedStation, Station

    _, _, station, _ = _cell("position")
    assert isinstance(station, Station) and not isinstance(station, SimulatedStation)


def test_executor_validator_and_recorder_import_nothing_simulation_only():
    """What runs on both stations must not pull in the simulated station (picking.station) or the robot
    side (picking.hardware.robot_side): checked in a fresh interpreter."""
    import subprocess
    import sys

    code = ("import sys, picking.execution, picking.validation, picking.recording, picking.hardware.station, "
            "picking.hardware.session, picking.hardware.realsense; "
            "bad = sorted(m for m in sys.modules if m in ('picking.station', 'picking.env', 'picking.collect', "
            "'picking.hardware.robot_side', 'picking.training')); print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
