"""What every real cell's station shares, whatever drives the arm (LCM: :mod:`picking.hardware.station`,
franky: :mod:`picking.hardware.franky`): the robot model and its frames, the diff-IK reference, the
workspace box, the operator's consent, the camera and the command cycle's pacing."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.all import DiagramBuilder, DiscreteDerivative, JacobianWrtVariable, RigidTransform, Simulator

from picking.cell import CAMERA_FRAME, TCP_FRAME, cell_frames
from picking.control import CartesianImpedanceController, ImpedanceGains, make_diff_ik
from picking.hardware.safety import OperatorAbort, SafetyStop, WallClock, ask_operator, check_workspace
from picking.robot import HAND_OPEN, READY_Q, make_control_plant, observation_camera_pose, solve_arm_ik
from picking.scenario import Scenario


class RealStation:
    """What every real cell's station shares, whatever drives the arm: the robot model and its frames, the
    diff-IK reference (speed-limited as in simulation), the workspace box, the operator's consent, the
    camera, and the command cycle's pacing. A backend (LCM here, franky in :mod:`picking.hardware.franky`)
    connects in ``_connect``, reads and commands the arm in ``_cycle`` and ``hold``, and names its ports in
    ``output``. ``clock`` (``now``, ``sleep_until``), ``confirm`` (question -> bool) and ``camera`` are
    injectable for tests."""

    backend = ""  # how the arm is driven, for the operator's question

    def __init__(self, scenario: Scenario, clock=None, confirm: Callable[[str], bool] = ask_operator, camera=None):
        if scenario.hardware is None:
            raise ValueError(f"{scenario.source}: no hardware: section; this scene is simulated")
        self.scenario, self.hw = scenario, scenario.hardware
        self.clock = clock if clock is not None else WallClock()
        self.confirm, self.camera = confirm, camera
        self.X_W_source_bin, self.X_W_place_bin = cell_frames(scenario)
        self.control_plant = make_control_plant(scenario)
        self._fk = self.control_plant.CreateDefaultContext()
        self._tcp = self.control_plant.GetFrameByName(TCP_FRAME)
        self.X_WC_observation = observation_camera_pose(self.X_W_source_bin, scenario.camera.observation_height)
        self.q_observation = solve_arm_ik(self.control_plant, CAMERA_FRAME, self.X_WC_observation, READY_Q,
                                          limit_margin=0.1)
        if self.q_observation is None:
            raise RuntimeError(f"no IK solution for the observation pose; check camera in {scenario.source}")
        self.X_WT_observation = self._forward(self.q_observation, TCP_FRAME)
        self._build_control()
        self.held: str | None = None  # why the arm was held, once it was
        self._confirmed = not self.hw.confirm_first_motion
        self._X_cmd: RigidTransform | None = None
        self._next: float | None = None

    # ----------------------------------------------------------------- control
    def _build_control(self) -> None:
        """Diff IK -> (v_ref) -> impedance, stepped once per command cycle on its own clock (k x period)."""
        period, plant = self.hw.control_period, self.control_plant
        builder = DiagramBuilder()
        diff_ik = builder.AddSystem(make_diff_ik(plant, TCP_FRAME, period, self.q_observation, self.hw.max_speed))
        impedance = builder.AddSystem(CartesianImpedanceController(
            plant, TCP_FRAME, ImpedanceGains(), np.asarray(self.hw.joint_torque_limits)))
        v_ref = builder.AddSystem(DiscreteDerivative(7, period))
        builder.Connect(diff_ik.GetOutputPort("joint_positions"), impedance.q_ref_port)
        builder.Connect(diff_ik.GetOutputPort("joint_positions"), v_ref.get_input_port())
        builder.Connect(v_ref.get_output_port(), impedance.v_ref_port)
        builder.ExportInput(diff_ik.GetInputPort("X_AE_desired"), "X_WT")
        builder.ExportInput(impedance.state_port, "arm_state")
        builder.ExportOutput(diff_ik.GetOutputPort("joint_positions"), "q_ref")
        builder.ExportOutput(impedance.GetOutputPort("torque"), "torque")
        self._control = builder.Build()
        self._control_sim = Simulator(self._control)
        self._control_ctx = self._control_sim.get_mutable_context()
        self._diff_ik, self._v_ref = diff_ik, v_ref

    def _reset_reference(self, q: np.ndarray) -> None:
        """Diff IK, the reference velocity and the commanded pose all at ``q``, at rest."""
        self._diff_ik.SetPositions(self._diff_ik.GetMyMutableContextFromRoot(self._control_ctx), q)
        state = self._v_ref.GetMyMutableContextFromRoot(self._control_ctx).get_mutable_discrete_state()
        state.get_mutable_vector(0).SetFromVector(q)
        state.get_mutable_vector(1).SetFromVector(q)
        state.get_mutable_vector(2).SetFromVector([2.0])
        self._X_cmd = self._forward(q, TCP_FRAME)

    def _step_reference(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One control period of diff IK towards the commanded pose from the measured state: the joint
        reference and our impedance torques (gravity compensated) towards it."""
        ctx = self._control_ctx
        self._control.GetInputPort("X_WT").FixValue(ctx, self._X_cmd)
        self._control.GetInputPort("arm_state").FixValue(ctx, np.concatenate([q, v]))
        self._control_sim.AdvanceTo(ctx.get_time() + self.hw.control_period)
        return (self._control.GetOutputPort("q_ref").Eval(ctx).copy(),
                self._control.GetOutputPort("torque").Eval(ctx).copy())

    # ----------------------------------------------------------------- the station ports
    def command(self, X_WT: RigidTransform | None = None, width: float | None = None) -> None:
        if self.held is not None:
            raise SafetyStop(f"the arm is held ({self.held}); no more commands")
        if X_WT is not None:
            check_workspace(X_WT.translation(), self.hw)  # before anything is sent
            self._X_cmd = X_WT
        if width is not None:
            self._width = float(np.clip(width, 0.0, HAND_OPEN))

    def time(self) -> float:
        return float(self.clock.now())

    def arm_positions(self) -> np.ndarray:
        return self.output("arm.position_measured")

    def tcp_pose(self) -> RigidTransform:
        return self._forward(self.arm_positions(), TCP_FRAME)

    def tcp_commanded(self) -> RigidTransform | None:
        return self._X_cmd

    def capture(self) -> dict:
        if self.camera is None:
            raise RuntimeError("no camera on this hardware station")
        self._refresh()  # the camera pose from the newest joint positions
        frame = self.camera.capture()
        return {**frame, "X_WC": self._forward(self.arm_positions(), CAMERA_FRAME)}

    def intrinsics(self):
        if self.camera is None:
            raise RuntimeError("no camera on this hardware station")
        return self.camera.intrinsics

    def advance(self, duration: float) -> None:
        """Runs command cycles for ``duration`` s of the clock; any exception on the way holds the arm."""
        if self.held is not None:
            raise SafetyStop(f"the arm is held ({self.held})")
        if not self._confirmed:
            if not self.confirm(f"{self.scenario.source}: the arm will move ({self.backend}, {self.hw.control_mode} "
                                f"mode, TCP speed <= {self.hw.max_speed} m/s). Is the cell clear?"):
                raise OperatorAbort("the operator did not confirm the first motion; nothing was sent")
            self._confirmed = True
        period = self.hw.control_period
        try:
            now = self.clock.now()
            end = now + duration
            if self._next is None or self._next < now - period:
                self._next = now  # the first cycle, or we fell behind: restart the schedule now
            while self._next < end - 1e-9:
                self.clock.sleep_until(self._next)
                self._cycle()
                self._next += period
            self.clock.sleep_until(end)
        except BaseException as e:
            if self.held is None:
                self.hold(f"{type(e).__name__} during a command cycle")
            raise

    def __enter__(self) -> RealStation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------------- what a backend provides
    def _connect(self) -> None:
        """Reaches the arm and the hand and makes the reference their measured state (``_reset_reference``)."""
        raise NotImplementedError

    def _refresh(self) -> None:
        """Takes in the newest measurements."""
        raise NotImplementedError

    def _cycle(self) -> None:
        """One command cycle: measure, check, step the reference (``_step_reference``), send."""
        raise NotImplementedError

    def output(self, name: str):
        raise NotImplementedError

    def hold(self, reason: str) -> None:
        """Stops the arm where it is and takes no more commands (``held`` says why)."""
        raise NotImplementedError

    def _camera_output(self, name: str, ports) -> object:
        if name.startswith("camera.") and self.camera is not None:
            frame = self.capture()
            return {"camera.rgb_image": frame["rgb"], "camera.depth_image": frame["depth"],
                    "camera.pose": frame["X_WC"]}[name]
        raise KeyError(f"no port {name!r} on the hardware station; ports: {', '.join(ports)}, camera.*")

    # ----------------------------------------------------------------- kinematics
    def _forward(self, q: np.ndarray, frame: str) -> RigidTransform:
        self.control_plant.SetPositions(self._fk, q)
        return self.control_plant.GetFrameByName(frame).CalcPoseInWorld(self._fk)

    def _tcp_speed(self, q: np.ndarray, v: np.ndarray) -> float:
        plant = self.control_plant
        plant.SetPositions(self._fk, q)
        J = plant.CalcJacobianTranslationalVelocity(self._fk, JacobianWrtVariable.kV, self._tcp, np.zeros(3),
                                                    plant.world_frame(), plant.world_frame())
        return float(np.linalg.norm(J @ v))
