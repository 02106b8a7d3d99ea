"""The picking station: one factory that turns a scenario into a running Drake diagram of the cell.

``make_station(scenario)`` builds MultibodyPlant + SceneGraph, a render-only SceneGraph (RenderEngineVtk,
:mod:`picking.render_scene`) for the wrist RGB-D sensor,
the arm driver (differential IK + Cartesian impedance) and the hand driver, and exports ports named for
what they carry:

=========================  ======  =========================================================
port                       kind    carries
=========================  ======  =========================================================
``arm.pose_commanded``     input   TCP pose in the world (robot base) frame, RigidTransform
``hand.width_commanded``   input   finger opening, m (the force limit is the scene's grasp_force)
``arm.position_measured``  output  7 joint positions, rad
``arm.velocity_measured``  output  7 joint velocities, rad/s
``arm.position_commanded`` output  7 joint positions the impedance controller tracks (diff-IK)
``arm.torque_commanded``   output  7 joint torques sent to the arm, N m
``hand.width_measured``    output  finger opening, m
``camera.rgb_image``       output  ImageRgba8U from the wrist D415
``camera.depth_image``     output  ImageDepth32F, metres
``camera.pose``            output  X_WC of the depth camera, RigidTransform
``body_poses``             output  every body's pose (simulation only; for viewers)
``query_object``           output  SceneGraph's QueryObject (simulation only; no render engine)
``render_query_object``    output  the render scene's QueryObject, for images (simulation only)
=========================  ======  =========================================================

The hardware station (:mod:`picking.hardware.station`) keeps the same ports over LCM and pyrealsense2;
nothing downstream of the ports changes. :class:`PickingStation` adds what only a simulator can do:
spawning objects, settling them and reading their true poses.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.all import (
    AbstractValue,
    AddMultibodyPlant,
    DiagramBuilder,
    DiscreteDerivative,
    LeafSystem,
    MultibodyPlant,
    MultibodyPlantConfig,
    PdControllerGains,
    QuaternionFloatingJoint,
    RgbdSensor,
    RigidTransform,
    Simulator,
)

from picking import cell
from picking.cell import BIN_WALL_HEIGHT, CAMERA_FRAME, SOURCE_BIN_INNER, TCP_FRAME, add_cell, make_parser, pose_to_transform
from picking.control import CartesianImpedanceController, HandDriver, ImpedanceGains, StateSplitter, make_diff_ik
from picking.objects import FAMILIES, ObjectFamily, object_sdf
from picking.perception import Intrinsics
from picking.render_scene import RenderScene
from picking.robot import HAND_OPEN, READY_Q, make_control_plant, observation_camera_pose, solve_arm_ik
from picking.scenario import Scenario
from picking.sleeping import CHECK_PERIOD, ObjectSleep
from picking.spawning import choose_objects, spawn_poses

PARK_ORIGIN = np.array([20.0, 0.0, -5.0])  # where unused objects wait, locked, out of every query


@dataclasses.dataclass
class SpawnedObject:
    """One body of the object pool."""

    index: int
    family: ObjectFamily
    size: np.ndarray
    body_name: str
    active: bool = False


class FramePose(LeafSystem):
    """Pose in world of a frame fixed to a body, from the plant's body poses (e.g. the camera)."""

    def __init__(self, body_index: int, X_BF: RigidTransform):
        super().__init__()
        self._body_index = int(body_index)
        self._X_BF = X_BF
        self.poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context, output) -> None:
        output.set_value(self.poses_port.Eval(context)[self._body_index] @ self._X_BF)


class PickingStation:
    """The simulated cell built once from a scenario; :meth:`reset` spawns a new episode in place.

    ``self.diagram`` has the ports of the module docstring; the class also holds the Simulator, the root
    context and the simulation-only operations (spawning, true object poses, teleporting the arm)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        builder = DiagramBuilder()
        physics = scenario.physics
        plant_config = MultibodyPlantConfig(
            time_step=physics.time_step, contact_model=physics.contact_model,
            discrete_contact_approximation=physics.discrete_contact_approximation,
            penetration_allowance=0.001)
        plant, scene_graph = AddMultibodyPlant(plant_config, builder)
        self.plant, self.scene_graph = plant, scene_graph
        self.models = add_cell(plant, scenario)
        self.objects = self._add_object_pool(plant)
        for joint_name in ("panda_finger_joint1", "panda_finger_joint2"):
            actuator = plant.GetJointActuatorByName(joint_name, self.models.hand)  # SDF names them after the joint
            # The plant's implicit PD on the fingers is stable at a 5 ms step; its effort limit is the
            # force limit of a Franka Hand grasp.
            actuator.set_controller_gains(PdControllerGains(p=3000.0, d=30.0))
            actuator.set_effort_limit(scenario.hand.grasp_force)
        self._configure_arm(plant)
        plant.Finalize()

        self.control_plant = make_control_plant(scenario)
        self.torque_limits = np.array([plant.get_joint_actuator(a).effort_limit()
                                       for a in plant.GetJointActuatorIndices(self.models.arm)])
        X_W_bin = plant.GetFrameByName("bin", self.models.source_bin).CalcPoseInWorld(plant.CreateDefaultContext())
        self.X_W_source_bin = X_W_bin
        self.X_W_place_bin = plant.GetFrameByName("bin", self.models.place_bin).CalcPoseInWorld(
            plant.CreateDefaultContext())
        self.X_WC_observation = observation_camera_pose(X_W_bin, scenario.camera.observation_height)
        q_obs = solve_arm_ik(self.control_plant, CAMERA_FRAME, self.X_WC_observation, READY_Q, limit_margin=0.1)
        if q_obs is None:
            raise RuntimeError("no IK solution for the observation pose; check camera.observation_height "
                               "and camera.extrinsic in " + scenario.source)
        self.q_observation = q_obs
        self._fk_context = self.control_plant.CreateDefaultContext()  # forward kinematics of measured joints
        self._tcp_frame = self.control_plant.GetFrameByName(TCP_FRAME)
        ctrl_ctx = self.control_plant.CreateDefaultContext()
        self.control_plant.SetPositions(ctrl_ctx, q_obs)
        self.X_WT_observation = self.control_plant.GetFrameByName(TCP_FRAME).CalcPoseInWorld(ctrl_ctx)

        driver_inputs, driver_outputs = self._add_drivers(builder, physics.time_step)

        # Wrist camera on the D415's depth_optical frame, rendered from a SceneGraph of its own (the
        # simulator's carries no render engine: see picking.render_scene).
        color_camera, depth_camera = cell.camera_cores(scenario)
        camera_frame = plant.GetFrameByName(CAMERA_FRAME, self.models.camera)
        camera_body = camera_frame.body()
        self.render_scene = RenderScene(builder, plant, scene_graph, cell.RENDERER, mounts=(camera_body,))
        sensor = builder.AddSystem(RgbdSensor(
            self.render_scene.frame_id(camera_body), camera_frame.GetFixedPoseInBodyFrame(),
            color_camera, depth_camera))
        sensor.set_name("wrist_camera")
        builder.Connect(self.render_scene.scene_graph.get_query_output_port(), sensor.query_object_input_port())
        # camera.pose is what the cell believes: the mount's true pose, times a calibration error when the
        # scene asks for one (to measure what a wrong extrinsic costs; identity by default).
        believed = camera_frame.GetFixedPoseInBodyFrame() @ pose_to_transform(scenario.camera.calibration_error)
        camera_pose = builder.AddSystem(FramePose(camera_body.index(), believed))
        builder.Connect(plant.get_body_poses_output_port(), camera_pose.poses_port)
        self.depth_camera = depth_camera

        for name, port in driver_inputs.items():
            builder.ExportInput(port, name)
        for name, port in driver_outputs.items():
            builder.ExportOutput(port, name)
        arm_state = builder.AddSystem(StateSplitter(7))
        builder.Connect(plant.get_state_output_port(self.models.arm), arm_state.GetInputPort("state"))
        builder.ExportOutput(arm_state.GetOutputPort("position"), "arm.position_measured")
        builder.ExportOutput(arm_state.GetOutputPort("velocity"), "arm.velocity_measured")
        builder.ExportOutput(sensor.color_image_output_port(), "camera.rgb_image")
        builder.ExportOutput(sensor.depth_image_32F_output_port(), "camera.depth_image")
        builder.ExportOutput(camera_pose.GetOutputPort("pose"), "camera.pose")
        builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
        builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
        builder.ExportOutput(self.render_scene.scene_graph.get_query_output_port(), "render_query_object")
        self.diagram = builder.Build()
        self.diagram.set_name("picking_station")

        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        # A station whose drivers listen elsewhere (LCM: picking.hardware.robot_side) has no command inputs.
        self._pose_input = self.diagram.GetInputPort("arm.pose_commanded") if driver_inputs else None
        self._width_input = self.diagram.GetInputPort("hand.width_commanded") if driver_inputs else None
        self.rng = np.random.default_rng(0)
        self.last_reset_stats: dict = {}
        self.sleep = ObjectSleep(plant, scene_graph, (self.models.arm, self.models.hand, self.models.camera),
                                 physics.sleep_margin, physics.sleep_speed, physics.sleep_after,
                                 self.object_joint, self.object_body) if physics.object_sleep else None

    # ----------------------------------------------------------------- construction helpers
    def _configure_arm(self, plant: MultibodyPlant) -> None:
        """Before Finalize: the arm's actuators take torques only (a robot-side driver may add PD gains)."""

    def _add_drivers(self, builder: DiagramBuilder, time_step: float) -> tuple[dict, dict]:
        """The arm driver (commanded pose -> diff IK -> impedance torques) and the hand driver; returns the
        ports to export (inputs, outputs) by station port name."""
        plant = self.plant
        diff_ik = builder.AddSystem(make_diff_ik(self.control_plant, TCP_FRAME, 2 * time_step, self.q_observation))
        diff_ik.set_name("diff_ik")
        impedance = builder.AddSystem(CartesianImpedanceController(
            self.control_plant, TCP_FRAME, ImpedanceGains(), self.torque_limits))
        impedance.set_name("impedance")
        builder.Connect(diff_ik.GetOutputPort("joint_positions"), impedance.q_ref_port)
        v_ref = builder.AddSystem(DiscreteDerivative(7, 2 * time_step))
        v_ref.set_name("v_ref")
        builder.Connect(diff_ik.GetOutputPort("joint_positions"), v_ref.get_input_port())
        builder.Connect(v_ref.get_output_port(), impedance.v_ref_port)
        builder.Connect(plant.get_state_output_port(self.models.arm), impedance.state_port)
        builder.Connect(impedance.GetOutputPort("torque"), plant.get_actuation_input_port(self.models.arm))
        self.diff_ik, self.v_ref = diff_ik, v_ref
        hand = builder.AddSystem(HandDriver())
        hand.set_name("hand_driver")
        builder.Connect(plant.get_state_output_port(self.models.hand), hand.state_port)
        builder.Connect(hand.GetOutputPort("desired_state"), plant.get_desired_state_input_port(self.models.hand))
        return ({"arm.pose_commanded": diff_ik.GetInputPort("X_AE_desired"), "hand.width_commanded": hand.width_port},
                {"arm.position_commanded": diff_ik.GetOutputPort("joint_positions"),
                 "arm.torque_commanded": impedance.GetOutputPort("torque"),
                 "hand.width_measured": hand.GetOutputPort("width_measured")})

    def _add_object_pool(self, plant: MultibodyPlant) -> list[SpawnedObject]:
        """Bodies for every object an episode may use; unused ones stay parked and locked."""
        spec = self.scenario.objects
        entries: list[tuple[ObjectFamily, np.ndarray]] = []
        if spec.placement == "listed":
            entries = [(FAMILIES[o.family], np.array(o.size)) for o in spec.listed]
        else:
            # Sizes spread over each family's range; fixed per build so episodes are reproducible.
            size_rng = np.random.default_rng(12345)
            for name in spec.families:
                fam = FAMILIES[name]
                for k in range(spec.pool_per_family):
                    u = (k + size_rng.uniform(0.0, 1.0, len(fam.dims))) / spec.pool_per_family
                    entries.append((fam, np.array(fam.low) + u * (np.array(fam.high) - np.array(fam.low))))
        pool = []
        self._object_bodies = []
        parser = make_parser(plant)
        for index, (fam, size) in enumerate(entries):
            name = f"object_{index:02d}_{fam.name}"
            (instance,) = parser.AddModelsFromString(object_sdf(name, fam, size), "sdf")
            body = plant.GetBodyByName("body", instance)
            plant.AddJoint(QuaternionFloatingJoint(f"{name}_float", plant.world_frame(), body.body_frame()))
            pool.append(SpawnedObject(index, fam, size, name))
            self._object_bodies.append(body)
        return pool

    # ----------------------------------------------------------------- ports and state
    def command(self, X_WT: RigidTransform | None = None, width: float | None = None) -> None:
        """Sets the commanded TCP pose and/or finger width (held until changed)."""
        if X_WT is not None:
            self._pose_input.FixValue(self.context, X_WT)
        if width is not None:
            self._width_input.FixValue(self.context, [width])

    def output(self, name: str):
        return self.diagram.GetOutputPort(name).Eval(self.context)

    def object_body(self, obj: SpawnedObject):
        return self._object_bodies[obj.index]

    def object_joint(self, obj: SpawnedObject) -> QuaternionFloatingJoint:
        return self.plant.GetJointByName(f"{obj.body_name}_float")

    def object_pose(self, obj: SpawnedObject) -> RigidTransform:
        return self.plant.EvalBodyPoseInWorld(self.plant_context, self.object_body(obj))

    def object_pose_in_bin(self, obj: SpawnedObject) -> RigidTransform:
        return self.X_W_source_bin.inverse() @ self.object_pose(obj)

    def active_objects(self) -> list[SpawnedObject]:
        return [o for o in self.objects if o.active]

    def in_source_bin(self, obj: SpawnedObject, margin: float = 0.0) -> bool:
        p = self.object_pose_in_bin(obj).translation()
        hx, hy = SOURCE_BIN_INNER[0] / 2 - margin, SOURCE_BIN_INNER[1] / 2 - margin
        return bool(abs(p[0]) <= hx and abs(p[1]) <= hy and -0.01 <= p[2] <= BIN_WALL_HEIGHT)

    def tcp_commanded(self) -> RigidTransform | None:
        """The TCP pose last commanded (the driver's input), None without driver inputs."""
        return None if self._pose_input is None else self._pose_input.Eval(self.context)

    def tcp_pose(self) -> RigidTransform:
        """The measured TCP pose: forward kinematics of the measured joints through the robot model, as a
        hardware station computes it (the interface, :class:`picking.station_interface.Station`)."""
        self.control_plant.SetPositions(self._fk_context, self.arm_positions())
        return self._tcp_frame.CalcPoseInWorld(self._fk_context)

    def time(self) -> float:
        return float(self.context.get_time())

    def arm_positions(self) -> np.ndarray:
        return self.plant.GetPositions(self.plant_context, self.models.arm)

    def set_arm(self, q: np.ndarray, width: float | None = None) -> None:
        """Teleports the arm (and fingers) to a configuration at rest and makes the drivers hold it."""
        plant, ctx = self.plant, self.plant_context
        plant.SetPositions(ctx, self.models.arm, q)
        plant.SetVelocities(ctx, self.models.arm, np.zeros(7))
        self.diff_ik.SetPositions(self.diff_ik.GetMyMutableContextFromRoot(self.context), q)
        # The reference-velocity filter remembers the last two references: make it see q at rest.
        derivative_state = self.v_ref.GetMyMutableContextFromRoot(self.context).get_mutable_discrete_state()
        derivative_state.get_mutable_vector(0).SetFromVector(q)
        derivative_state.get_mutable_vector(1).SetFromVector(q)
        derivative_state.get_mutable_vector(2).SetFromVector([2.0])
        ctrl_ctx = self.control_plant.CreateDefaultContext()
        self.control_plant.SetPositions(ctrl_ctx, q)
        self.command(X_WT=self.control_plant.GetFrameByName(TCP_FRAME).CalcPoseInWorld(ctrl_ctx))
        if width is not None:
            plant.SetPositions(ctx, self.models.hand, [width / 2, width / 2])
            plant.SetVelocities(ctx, self.models.hand, [0.0, 0.0])
            self.command(width=width)

    def park(self, obj: SpawnedObject) -> None:
        """Takes an object out of the scene (after a grasp in training, or unused this episode)."""
        joint = self.object_joint(obj)
        joint.Unlock(self.plant_context)
        joint.SetPose(self.plant_context, RigidTransform(PARK_ORIGIN + [0.3 * obj.index, 0.0, 0.0]))
        joint.set_angular_velocity(self.plant_context, np.zeros(3))
        joint.set_translational_velocity(self.plant_context, np.zeros(3))
        joint.Lock(self.plant_context)
        obj.active = False
        if self.sleep is not None:
            self.sleep.forget(obj)

    def place(self, obj: SpawnedObject, X_BinO: RigidTransform) -> None:
        """Puts an object at a pose in the source bin frame, at rest, free to move."""
        joint = self.object_joint(obj)
        joint.Unlock(self.plant_context)
        joint.SetPose(self.plant_context, self.X_W_source_bin @ X_BinO)
        joint.set_angular_velocity(self.plant_context, np.zeros(3))
        joint.set_translational_velocity(self.plant_context, np.zeros(3))
        obj.active = True
        if self.sleep is not None:
            self.sleep.wake(obj)

    def max_object_speed(self) -> float:
        speeds = [np.linalg.norm(self.plant.EvalBodySpatialVelocityInWorld(
            self.plant_context, self.object_body(o)).translational()) for o in self.active_objects()]
        return float(max(speeds, default=0.0))

    def advance(self, duration: float) -> None:
        end = self.context.get_time() + duration
        if self.sleep is None:
            self.simulator.AdvanceTo(end)
            return
        while self.context.get_time() < end - 1e-9:  # objects wake and sleep every CHECK_PERIOD (picking.sleeping)
            self.sleep.update(self.plant_context, self.context)
            self.simulator.AdvanceTo(min(self.context.get_time() + CHECK_PERIOD, end))

    def settle(self, max_time: float | None = None, chunk: float = 0.1) -> float:
        """Simulates until every active object is slower than the threshold; returns simulated seconds."""
        max_time = self.scenario.settle.max_time if max_time is None else max_time
        start = self.context.get_time()
        while self.context.get_time() - start < max_time - 1e-9:
            self.advance(chunk)
            if self.max_object_speed() < self.scenario.settle.speed_threshold:
                break
        return self.context.get_time() - start

    # ----------------------------------------------------------------- episodes
    def reset(self, seed: int) -> dict:
        """Spawns a new episode in the built diagram, settles it and respawns objects that left the bin.

        Deterministic for a seed: the whole context goes back to its defaults first.
        """
        wall_start = time.perf_counter()
        self.rng = rng = np.random.default_rng(seed)
        self.diagram.SetDefaultContext(self.context)
        self.context.SetTime(0.0)
        self.simulator.Initialize()
        self.set_arm(self.q_observation, width=HAND_OPEN)
        for obj in self.objects:
            self.park(obj)
        chosen = choose_objects(self.scenario.objects, self.objects, rng)
        poses = spawn_poses(self.scenario.objects, chosen, rng)
        for obj, X in zip(chosen, poses):
            self.place(obj, X)
        self.simulator.Initialize()
        sim_time = self.settle()
        respawns = 0
        for _ in range(self.scenario.settle.max_respawns):
            outside = [o for o in chosen if not self.in_source_bin(o)]
            if not outside:
                break
            respawns += len(outside)
            for obj, X in zip(outside, spawn_poses(self.scenario.objects, outside, rng, placement="random")):
                self.place(obj, X)
            sim_time += self.settle()
        for obj in chosen:
            if not self.in_source_bin(obj):
                self.park(obj)  # give up on it rather than start an episode with an object outside
        self.last_reset_stats = {
            "seed": seed, "objects": len(self.active_objects()), "respawned": respawns,
            "simulated_s": sim_time, "wall_s": time.perf_counter() - wall_start,
        }
        return self.last_reset_stats

    # ----------------------------------------------------------------- perception inputs
    def capture(self) -> dict:
        """RGB, depth and camera pose at the current state (renders now)."""
        rgb = np.array(self.output("camera.rgb_image").data, copy=True)[:, :, :3]
        depth = np.array(self.output("camera.depth_image").data, copy=True)[:, :, 0]
        return {"rgb": rgb, "depth": depth, "X_WC": self.output("camera.pose")}

    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_depth_camera(self.depth_camera)


def make_station(scenario: Scenario) -> PickingStation:
    """The one factory: a scenario in, the simulated picking station out."""
    return PickingStation(scenario)
