"""Adds the picking cell (table, Panda, hand, wrist D415, two bins) to a MultibodyPlant.

The same function builds the simulated plant, the plant the controllers use (arm + hand only, fingers
welded) and the collision-query plant the validator uses, so all three agree on the geometry.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.all import (
    LoadModelDirectives,
    ModelInstanceIndex,
    MultibodyPlant,
    Parser,
    ProcessModelDirectives,
    RigidTransform,
    RollPitchYaw,
)

from picking.scenario import MODELS_DIR, Pose, Scenario

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP_FRAME = "tcp"
CAMERA_FRAME = "depth_optical"
SOURCE_BIN_INNER = (0.30, 0.40)  # m, inner x/y size of the source bin (models/bin)
BIN_WALL_HEIGHT = 0.20  # m


def pose_to_transform(pose: Pose) -> RigidTransform:
    return RigidTransform(RollPitchYaw(np.radians(pose.rpy_deg)), np.asarray(pose.xyz, dtype=float))


def make_parser(plant: MultibodyPlant) -> Parser:
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


# Joint position limits, rad, joints 1-7 (Franka's datasheets). The Panda's are those of
# models/panda/panda_arm.sdf; the FR3 has the same kinematics with joint 6's lower limit 32 degrees higher, joint
# 4's upper 5 degrees lower and the others a little different.
ARM_JOINT_LIMITS = {
    "panda": ((-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
              (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)),
    "fr3": ((-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
            (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159)),
}


def set_arm_limits(plant: MultibodyPlant, arm: ModelInstanceIndex, model: str) -> None:
    """Gives the arm's seven joints the position limits of ``model`` (a key of ARM_JOINT_LIMITS); before
    Finalize."""
    lower, upper = ARM_JOINT_LIMITS[model]
    for i, (lo, hi) in enumerate(zip(lower, upper), start=1):
        plant.GetJointByName(f"panda_joint{i}", arm).set_position_limits([lo], [hi])


@dataclasses.dataclass
class CellModels:
    arm: ModelInstanceIndex
    hand: ModelInstanceIndex
    camera: ModelInstanceIndex
    source_bin: ModelInstanceIndex
    place_bin: ModelInstanceIndex
    table: ModelInstanceIndex


def add_cell(plant: MultibodyPlant, scenario: Scenario, *, robot_only: bool = False,
             weld_fingers_at: float | None = None) -> CellModels:
    """Adds the cell to ``plant`` (not finalized). ``robot_only`` leaves out table and bins (the control
    plant); ``weld_fingers_at`` replaces the finger joints by welds at that opening per finger, so the
    model has exactly the arm's 7 degrees of freedom."""
    parser = make_parser(plant)
    directives = LoadModelDirectives(str(MODELS_DIR / "cell.dmd.yaml"))
    if robot_only:
        keep = {"panda", "panda_hand"}
        directives.directives = [
            d for d in directives.directives
            if (d.add_model and d.add_model.name in keep) or (d.add_weld and d.add_weld.child.split("::")[0] in keep)
        ]
    added = {m.model_name: m.model_instance for m in ProcessModelDirectives(directives, plant, parser)}
    if scenario.robot.model != "panda":  # the Panda's limits are the model file's own
        set_arm_limits(plant, added["panda"], scenario.robot.model)
    if scenario.board.enabled and not robot_only and "source_bin" in added:
        from picking.board import add_board

        add_board(plant, parser, plant.GetFrameByName("bin", added["source_bin"]), scenario.board)
    (camera,) = parser.AddModels(str(MODELS_DIR / "d415" / "d415.sdf"))
    hand = added["panda_hand"]
    plant.WeldFrames(plant.GetFrameByName("panda_hand", hand), plant.GetFrameByName(CAMERA_FRAME, camera),
                     pose_to_transform(scenario.camera.extrinsic))
    if weld_fingers_at is not None:
        for joint_name in FINGER_JOINTS:
            joint = plant.GetJointByName(joint_name, hand)
            parent, child = joint.frame_on_parent(), joint.frame_on_child()
            # Same relative pose as the prismatic joint at q = weld_fingers_at.
            X_PC = RigidTransform(np.asarray(joint.translation_axis()) * weld_fingers_at)
            plant.RemoveJointActuator(plant.GetJointActuatorByName(joint_name, hand))
            plant.RemoveJoint(joint)
            plant.WeldFrames(parent, child, X_PC)
    invalid = ModelInstanceIndex(0)
    return CellModels(
        arm=added["panda"], hand=hand, camera=camera,
        source_bin=added.get("source_bin", invalid), place_bin=added.get("place_bin", invalid),
        table=added.get("table", invalid),
    )


def cell_frames(scenario: Scenario) -> tuple[RigidTransform, RigidTransform]:
    """The source and place bins' frames in the robot base frame, from the cell model."""
    plant = MultibodyPlant(0.0)
    models = add_cell(plant, scenario)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    return (plant.GetFrameByName("bin", models.source_bin).CalcPoseInWorld(ctx),
            plant.GetFrameByName("bin", models.place_bin).CalcPoseInWorld(ctx))


RENDERER = "vtk"  # the render engine's name in SceneGraph (RenderEngineVtk)


def camera_cores(scenario: Scenario):
    """D415-like intrinsics from the scene (CameraConfig does the pinhole maths): (ColorRenderCamera,
    DepthRenderCamera)."""
    from pydrake.systems.sensors import CameraConfig

    cam = scenario.camera
    config = CameraConfig(width=cam.width, height=cam.height, focal=CameraConfig.FovDegrees(y=cam.fov_y_deg),
                          clipping_near=0.01, clipping_far=5.0, z_near=cam.depth_range[0],
                          z_far=cam.depth_range[1], renderer_name=RENDERER, rgb=True, depth=True)
    return config.MakeCameras()

