"""Checks on the model files in models/: they parse, the arm's kinematics and limits are Franka's, the
generated SDFs are up to date, and the hand, camera, bin and table have the frames and sizes the station
relies on."""

from __future__ import annotations

import importlib.util
import math
import pathlib

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

MODELS = pathlib.Path(__file__).resolve().parent.parent / "models"
PACKAGE_XML = MODELS / "package.xml"
URL = "package://picking_models/"

# Franka's published figures, typed in again here so the tests do not just read back the generator.
DH_A = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
DH_D = [0.333, 0, 0.316, 0, 0.384, 0, 0]
DH_ALPHA = [0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]
FLANGE_D = 0.107
Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
V_MAX = [2.175] * 4 + [2.61] * 3
TAU_MAX = [87] * 4 + [12] * 3
HOME = [0, -math.pi / 4, 0, -3 * math.pi / 4, 0, math.pi / 2, math.pi / 4]
X_LINK8_HAND = RigidTransform(RotationMatrix.MakeZRotation(-math.pi / 4))


class Cell:
    """A plant + scene graph holding the given models, finalized, with a default context."""

    def __init__(self, *files: str, weld=None):
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.005)
        parser = Parser(self.plant)
        parser.package_map().AddPackageXml(str(PACKAGE_XML))
        self.instances = [parser.AddModelsFromUrl(URL + f)[0] for f in files]
        if weld:
            weld(self.plant)
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)
        self.inspector = self.scene_graph.model_inspector()

    def frame(self, name):
        return self.plant.GetFrameByName(name)

    def query(self):
        return self.scene_graph.get_query_output_port().Eval(self.scene_graph.GetMyContextFromRoot(self.context))

    def distances_to_point(self, p_WQ, threshold=1.0):
        """Signed distance from a world point to each collision geometry, keyed by (body, geometry) name."""
        def key(g):
            body = self.plant.GetBodyFromFrameId(self.inspector.GetFrameId(g))
            return body.name(), self.inspector.GetName(g).split("::")[-1]
        return {key(d.id_G): d.distance
                for d in self.query().ComputeSignedDistanceToPoint(np.asarray(p_WQ, float), threshold)}

    def collision_geometries(self, body_name):
        body = self.plant.GetBodyByName(body_name)
        return self.plant.GetCollisionGeometriesForBody(body)


def is_rigid_hydroelastic(props):
    # pydrake cannot read the compliance_type value itself; a compliant geometry must carry a modulus,
    # a rigid one has none.
    return (props.HasProperty("hydroelastic", "compliance_type")
            and not props.HasProperty("hydroelastic", "hydroelastic_modulus"))


def weld_arm_and_hand(plant):
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0"))
    plant.WeldFrames(plant.GetFrameByName("panda_link8"), plant.GetFrameByName("panda_hand"), X_LINK8_HAND)


def weld_arm(plant):
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0"))


@pytest.fixture(scope="module")
def arm():
    return Cell("panda/panda_arm.sdf", weld=weld_arm)


@pytest.fixture(scope="module")
def hand():
    return Cell("panda/panda_hand.sdf", weld=lambda p: p.WeldFrames(p.world_frame(), p.GetFrameByName("panda_hand")))


@pytest.mark.parametrize("file, model, bodies, frames", [
    ("panda/panda_arm.sdf", "panda", [f"panda_link{i}" for i in range(8)], ["panda_link8"]),
    ("panda/panda_hand.sdf", "panda_hand", ["panda_hand", "panda_leftfinger", "panda_rightfinger"], ["tcp"]),
    ("d415/d415.sdf", "d415", ["d415"], ["depth_optical"]),
    ("bin/bin.sdf", "bin", ["bin"], ["inner_floor"]),
    ("table/table.sdf", "table", ["table"], []),
])
def test_model_parses_with_expected_names(file, model, bodies, frames):
    cell = Cell(file)
    plant = cell.plant
    (instance,) = cell.instances
    assert plant.GetModelInstanceName(instance) == model
    for name in bodies:
        body = plant.GetBodyByName(name, instance)
        assert len(plant.GetCollisionGeometriesForBody(body)) > 0, name
        assert len(cell.inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), Role.kIllustration)) > 0
        # Drake checks this on parse already; it stays here so a hand-edited tensor fails loudly.
        assert body.default_rotational_inertia().CouldBePhysicallyValid(), name
    for name in frames:
        assert plant.HasFrameNamed(name, instance)


def test_arm_joint_names_and_types(arm):
    for i in range(1, 8):
        joint = arm.plant.GetJointByName(f"panda_joint{i}")
        assert joint.type_name() == "revolute"
        assert joint.parent_body().name() == f"panda_link{i - 1}"
        assert joint.child_body().name() == f"panda_link{i}"
    assert arm.frame("panda_link8").body().name() == "panda_link7"


def modified_dh_flange(q):
    """X_link0_link8 from Craig's modified DH: each step RotX(alpha) TransX(a) RotZ(q) TransZ(d)."""
    def rot_x(t):
        c, s = math.cos(t), math.sin(t)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def rot_z(t):
        c, s = math.cos(t), math.sin(t)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def trans(x, y, z):
        T = np.eye(4)
        T[:3, 3] = (x, y, z)
        return T

    T = np.eye(4)
    for a, d, alpha, qi in zip(DH_A, DH_D, DH_ALPHA, q):
        T = T @ rot_x(alpha) @ trans(a, 0, 0) @ rot_z(qi) @ trans(0, 0, d)
    return T @ trans(0, 0, FLANGE_D)


def test_forward_kinematics_matches_modified_dh(arm):
    rng = np.random.default_rng(20190401)
    link0, link8 = arm.frame("panda_link0"), arm.frame("panda_link8")
    for _ in range(25):
        q = rng.uniform(Q_MIN, Q_MAX)
        arm.plant.SetPositions(arm.plant_context, q)
        X = arm.plant.CalcRelativeTransform(arm.plant_context, link0, link8)
        T = modified_dh_flange(q)
        assert np.linalg.norm(X.translation() - T[:3, 3]) < 1e-3, q
        angle = RotationMatrix(X.rotation().matrix().T @ T[:3, :3]).ToAngleAxis().angle()
        assert math.degrees(angle) < 0.1, q


def test_zero_configuration_is_franka_s(arm):
    # Known figure: at q = 0 the flange is at (0.088, 0, 0.926) m, pointing down.
    arm.plant.SetPositions(arm.plant_context, np.zeros(7))
    X = arm.plant.CalcRelativeTransform(arm.plant_context, arm.frame("panda_link0"), arm.frame("panda_link8"))
    np.testing.assert_allclose(X.translation(), [0.088, 0, 0.926], atol=1e-6)
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-6)


def test_arm_limits_are_franka_s(arm):
    plant = arm.plant
    np.testing.assert_allclose(plant.GetPositionLowerLimits(), Q_MIN)
    np.testing.assert_allclose(plant.GetPositionUpperLimits(), Q_MAX)
    np.testing.assert_allclose(plant.GetVelocityUpperLimits(), V_MAX)
    np.testing.assert_allclose(plant.GetVelocityLowerLimits(), -np.array(V_MAX))
    assert plant.num_actuators() == 7
    for i in range(1, 8):
        actuator = plant.GetJointActuatorByName(f"panda_joint{i}")
        assert actuator.joint().name() == f"panda_joint{i}"
        assert actuator.effort_limit() == pytest.approx(TAU_MAX[i - 1])
        assert actuator.default_reflected_inertia() == pytest.approx(0.3 if i <= 4 else 0.1)
        assert actuator.joint().default_damping() == pytest.approx(0.5)


def test_generated_sdfs_are_up_to_date():
    spec = importlib.util.spec_from_file_location("make_panda", MODELS / "panda" / "make_panda.py")
    make_panda = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_panda)
    assert (MODELS / "panda" / "panda_arm.sdf").read_text() == make_panda.arm_sdf()
    assert (MODELS / "panda" / "panda_hand.sdf").read_text() == make_panda.hand_sdf()


def test_hand_fingers_and_tcp(hand):
    plant = hand.plant
    left, right = plant.GetJointByName("panda_finger_joint1"), plant.GetJointByName("panda_finger_joint2")
    assert (left.child_body().name(), right.child_body().name()) == ("panda_leftfinger", "panda_rightfinger")
    for joint in (left, right):
        assert joint.type_name() == "prismatic"
        assert joint.position_lower_limits()[0] == 0
        assert joint.position_upper_limits()[0] == pytest.approx(0.04)
        actuator = plant.GetJointActuatorByName(joint.name())
        assert actuator.effort_limit() == pytest.approx(70)
        assert actuator.default_reflected_inertia() > 0
    np.testing.assert_allclose(left.translation_axis(), [0, 1, 0])
    np.testing.assert_allclose(right.translation_axis(), [0, -1, 0])
    assert plant.GetBodyByName("panda_hand").default_mass() == pytest.approx(0.73)
    X_HT = plant.GetFrameByName("tcp").GetFixedPoseInBodyFrame()
    np.testing.assert_allclose(X_HT.translation(), [0, 0, 0.1034])
    assert X_HT.rotation().IsExactlyIdentity()


@pytest.mark.parametrize("q1, q2", [(0.0, 0.0), (0.01, 0.025), (0.04, 0.04)])
def test_opening_equals_q1_plus_q2(hand, q1, q2):
    # The hand is welded at the world origin, so the tcp is at (0, 0, 0.1034) and each pad's inner face
    # must be exactly q away from it; the opening (pad to pad) is then q1 + q2, 0 .. 0.08 m.
    hand.plant.SetPositions(hand.plant_context, [q1, q2])
    d = hand.distances_to_point([0, 0, 0.1034], threshold=0.2)
    assert d["panda_leftfinger", "pad"] == pytest.approx(q1, abs=1e-9)
    assert d["panda_rightfinger", "pad"] == pytest.approx(q2, abs=1e-9)


def test_pads_are_compliant_hydroelastic_and_housing_is_point_contact(hand):
    for side in ("left", "right"):
        ids = hand.collision_geometries(f"panda_{side}finger")
        pads = [g for g in ids if hand.inspector.GetName(g).endswith("pad")]
        assert len(pads) == 1
        props = hand.inspector.GetProximityProperties(pads[0])
        assert props.HasProperty("hydroelastic", "compliance_type")
        assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == pytest.approx(5e6)
        assert props.GetProperty("material", "coulomb_friction").dynamic_friction() == pytest.approx(1.0)
    for g in hand.collision_geometries("panda_hand"):
        assert not hand.inspector.GetProximityProperties(g).HasGroup("hydroelastic")


def test_arm_with_hand_home_pose_is_collision_free_and_tcp_is_placed():
    cell = Cell("panda/panda_arm.sdf", "panda/panda_hand.sdf", weld=weld_arm_and_hand)
    plant, (panda, panda_hand) = cell.plant, cell.instances
    plant.SetPositions(cell.plant_context, panda, np.zeros(7))
    plant.SetPositions(cell.plant_context, panda_hand, [0.04, 0.04])
    X = plant.CalcRelativeTransform(cell.plant_context, cell.frame("panda_link0"), cell.frame("tcp"))
    np.testing.assert_allclose(X.translation(), [0.088, 0, 0.926 - 0.1034], atol=1e-6)
    plant.SetPositions(cell.plant_context, panda, HOME)
    assert not cell.query().HasCollisions()


def test_camera_optical_frame_follows_drake_convention():
    cell = Cell("d415/d415.sdf")
    body = cell.plant.GetBodyByName("d415")
    assert body.default_mass() == pytest.approx(0.072)
    X_BC = cell.frame("depth_optical").GetFixedPoseInBodyFrame()
    # +Z out of the lens (the front face is at z = +0.010), +X right, +Y down: the body's own axes.
    assert X_BC.rotation().IsExactlyIdentity()
    np.testing.assert_allclose(X_BC.translation(), [0, 0, 0.010])
    (g,) = cell.collision_geometries("d415")
    np.testing.assert_allclose(cell.inspector.GetShape(g).size(), [0.099, 0.023, 0.020])


def test_bin_inner_size_floor_and_walls():
    cell = Cell("bin/bin.sdf", weld=lambda p: p.WeldFrames(p.world_frame(), p.GetFrameByName("bin")))

    def nearest(p):
        return min(cell.distances_to_point(p).values())

    # Inside the bin, the clearance to the nearest surface is set by the inner faces at x = +-0.15,
    # y = +-0.20 and the floor top at z = 0.
    assert nearest([0, 0, 0.1]) == pytest.approx(0.1)
    assert nearest([0, 0, 0.002]) == pytest.approx(0.002)
    assert nearest([0.148, 0, 0.1]) == pytest.approx(0.002)
    assert nearest([-0.148, 0, 0.1]) == pytest.approx(0.002)
    assert nearest([0, 0.198, 0.1]) == pytest.approx(0.002)
    assert nearest([0, -0.198, 0.1]) == pytest.approx(0.002)
    # Walls are 1 cm thick and 0.20 m tall above the inner floor; the floor is 5 cm thick.
    assert nearest([0.155, 0, 0.21]) == pytest.approx(0.01)
    assert nearest([0.165, 0, 0.1]) == pytest.approx(0.005)
    assert nearest([0, 0, -0.06]) == pytest.approx(0.01)
    assert nearest([0.0, 0.0, -0.02]) < 0
    assert cell.frame("inner_floor").GetFixedPoseInBodyFrame().IsExactlyIdentity()
    for g in cell.collision_geometries("bin"):
        props = cell.inspector.GetProximityProperties(g)
        assert is_rigid_hydroelastic(props)
        assert props.GetProperty("material", "coulomb_friction").dynamic_friction() == pytest.approx(0.5)


def test_table_top_surface_is_at_model_z_zero():
    cell = Cell("table/table.sdf", weld=lambda p: p.WeldFrames(p.world_frame(), p.GetFrameByName("table")))
    d = cell.distances_to_point([0.3, -0.2, 0.04])
    assert min(d.values()) == pytest.approx(0.04)
    (g,) = cell.collision_geometries("table")
    np.testing.assert_allclose(cell.inspector.GetShape(g).size(), [1.6, 1.6, 0.05])
    assert is_rigid_hydroelastic(cell.inspector.GetProximityProperties(g))
