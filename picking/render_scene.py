"""A second SceneGraph that only the cameras read: the cell's perception geometry on its own, so that the
simulator's SceneGraph carries no render engine.

SceneGraph pushes every frame's pose to each of its render engines whenever it updates poses, and the
contact solver asks for updated poses at every plant step: with RenderEngineVtk in the simulator's
SceneGraph that was 11-14 % of the simulator's wall time here (measured: objects at rest and dropped,
the same states bit for bit without it). Here the render engine lives in a SceneGraph whose poses are
computed from the plant's body poses only when an image is asked for (a capture, a view).

The copy is made once, after the plant is finalized: every geometry with the perception role, on the
frame of its body (or anchored), with the same shape, pose in frame and perception properties. Geometry
added to the simulator's SceneGraph afterwards is not seen by the cameras.
"""

from __future__ import annotations

from pydrake.all import (
    AbstractValue,
    DiagramBuilder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    LeafSystem,
    MakeRenderEngineVtk,
    MultibodyPlant,
    RenderEngineVtkParams,
    RigidTransform,
    Role,
    SceneGraph,
)


def _scoped(plant: MultibodyPlant, body) -> str:
    """A body's name with its model instance's (frame names must be unique within a source)."""
    return f"{plant.GetModelInstanceName(body.model_instance())}::{body.name()}"


class BodyFramePoses(LeafSystem):
    """The plant's body poses (``body_poses``) -> the render scene's FramePoseVector (``frame_poses``)."""

    def __init__(self, frames: dict[int, object]):
        super().__init__()
        self._frames = dict(frames)  # body index -> FrameId in the render scene
        self.body_poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("frame_poses", lambda: AbstractValue.Make(FramePoseVector()), self._calc)

    def _calc(self, context, output) -> None:
        poses = self.body_poses_port.Eval(context)
        vector = output.get_mutable_value()
        vector.clear()
        for body_index, frame_id in self._frames.items():
            vector.set_value(frame_id, poses[body_index])


class RenderScene:
    """The render-only SceneGraph of a finalized ``plant`` (see the module docstring).

    ``scene_graph``: its SceneGraph, with the render engine ``renderer_name``; ``frame_id(body)``: the frame
    a sensor mounted on that body names as its parent (``mounts``: bodies that get a frame even without
    perception geometry of their own).
    """

    def __init__(self, builder: DiagramBuilder, plant: MultibodyPlant, simulator_scene_graph: SceneGraph,
                 renderer_name: str, mounts: tuple = ()):
        self.scene_graph = builder.AddSystem(SceneGraph())
        self.scene_graph.set_name("render_scene_graph")
        self.scene_graph.AddRenderer(renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams()))
        source = self.scene_graph.RegisterSource("render_copy")
        inspector = simulator_scene_graph.model_inspector()
        world = inspector.world_frame_id()
        self._frames: dict[int, object] = {}
        for geometry_id in inspector.GetAllGeometryIds(Role.kPerception):
            frame = inspector.GetFrameId(geometry_id)
            instance = GeometryInstance(inspector.GetPoseInFrame(geometry_id), inspector.GetShape(geometry_id),
                                        inspector.GetName(geometry_id))
            instance.set_perception_properties(inspector.GetPerceptionProperties(geometry_id))
            if frame == world:
                self.scene_graph.RegisterAnchoredGeometry(source, instance)
                continue
            body = plant.GetBodyFromFrameId(frame)
            if body is None:
                raise ValueError(f"perception geometry {inspector.GetName(geometry_id)!r} is on a frame that is "
                                 "not a plant body's: the render scene cannot pose it")
            self.scene_graph.RegisterGeometry(source, self._frame_of(plant, source, body), instance)
        for body in mounts:
            self._frame_of(plant, source, body)
        poses = builder.AddSystem(BodyFramePoses(self._frames))
        poses.set_name("render_frame_poses")
        builder.Connect(plant.get_body_poses_output_port(), poses.body_poses_port)
        builder.Connect(poses.GetOutputPort("frame_poses"), self.scene_graph.get_source_pose_port(source))

    def _frame_of(self, plant: MultibodyPlant, source, body) -> object:
        """The render scene's frame that follows ``body``, registered the first time it is asked for."""
        index = int(body.index())
        if index not in self._frames:
            self._frames[index] = self.scene_graph.RegisterFrame(source, GeometryFrame(_scoped(plant, body)))
        return self._frames[index]

    def frame_id(self, body) -> object:
        """The render scene's frame of a plant body that carries perception geometry (a camera's mount)."""
        if int(body.index()) not in self._frames:
            raise ValueError(f"body {body.name()!r} has no frame in the render scene: pass it in mounts")
        return self._frames[int(body.index())]
