#!/usr/bin/env python3
"""Writes panda_arm.sdf and panda_hand.sdf next to this file.

Run ``python models/panda/make_panda.py`` after changing any number below; both SDFs are committed and
tests/test_models.py checks that they equal this script's output.

The model is written from published figures only (no meshes or files from other projects):

* Kinematics: Franka's modified (Craig) DH table for the Panda, as in Franka's FCI documentation
  ("Robot and interface specifications" / "Denavit-Hartenberg parameters").
* Joint position, velocity, acceleration and torque limits: Franka's Panda datasheet (same page).
* Link masses, centres of mass and inertia tensors of links 1-7: Gaz, Cognetti, Oliva, Robuffo Giordano,
  De Luca, "Dynamic Identification of the Franka Emika Panda Robot With Retrieval of Feasible
  Parameters Using Penalty-Based Optimization", IEEE RA-L 4(4), 2019 (the identified feasible set).
* Everything else (collision and visual shapes, reflected inertias, damping, the hand's inertia) is our
  own estimate and is marked as such where it is set.

Frame conventions: link i's frame is Franka's DH frame i, so joint i turns about link i's z axis and
``panda_link8`` (the flange) is 0.107 m along link 7's z axis. The hand's frame has z along the approach
direction and the fingers move along +-y; it is welded to ``panda_link8`` with
``X_link8_hand = RotZ(-pi/4)`` (Franka's mounting), which the station does, not this file.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent

# ---------------------------------------------------------------------------------------------------
# Kinematics and limits (Franka FCI documentation / datasheet).
# Row i of the DH table gives (a_{i-1}, d_i, alpha_{i-1}) in Craig's convention:
#   X_{i-1,i}(q_i) = RotX(alpha) * TransX(a) * RotZ(q_i) * TransZ(d)
DH_A = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
DH_D = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
DH_ALPHA = [0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]
FLANGE_D = 0.107

Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]  # rad
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]  # rad
V_MAX = [2.175] * 4 + [2.61] * 3  # rad/s
A_MAX = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]  # rad/s^2
TAU_MAX = [87.0] * 4 + [12.0] * 3  # N m

# Franka does not publish rotor inertias or gear ratios. These are estimates of the harmonic-drive
# reflected inertia (rotor inertia times gear ratio squared). They matter for simulation, not just
# realism: without them the wrist joints' effective inertia is ~0.01 kg m^2 and an explicit joint PD
# torque controller at a 5 ms step oscillates (measured: kd = 8 N m s/rad on joints 5-7 is stable
# with these values and chatters at ~4 rad/s without them). Drake only uses the product rotor_inertia * ratio^2,
# so the reflected value is written directly with a gear ratio of 1.
REFLECTED_INERTIA = [0.3] * 4 + [0.1] * 3  # kg m^2
JOINT_DAMPING = 0.5  # N m s/rad, estimate; small viscous friction

# ---------------------------------------------------------------------------------------------------
# Mass properties: (mass kg, centre of mass in the link frame m, (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) kg m^2
# about the centre of mass, in link-frame axes). Links 1-7: Gaz et al. 2019, identified feasible
# parameters (the same figures circulate in several public Panda models; ours were cross-checked against
# independent transcriptions, with Ixz = 0.006772 and Iyz = 0.019169 for link 1). Every tensor passes
# Drake's physical-validity check as published, so none was altered. Link 1's Ixx/Iyy look large for
# 5 kg; with link 0 welded, link 1 only ever turns about its z axis, so they never enter the arm's
# joint-space dynamics.
LINK_MASS_PROPERTIES = {
    # Link 0 is welded to the world and was not identified; a rough estimate for a 0.63 kg shell.
    0: (0.63, (-0.041, 0.0, 0.05), (0.00315, 0.00388, 0.004285, 0.0, 0.00015, 0.0)),
    1: (4.970684, (0.003875, 0.002081, -0.04762), (0.70337, 0.70661, 0.009117, -0.000139, 0.006772, 0.019169)),
    2: (0.646926, (-0.003141, -0.02872, 0.003495), (0.007962, 0.02811, 0.025995, -0.003925, 0.010254, 0.000704)),
    3: (3.228604, (0.027518, 0.039252, -0.066502), (0.037242, 0.036155, 0.01083, -0.004761, -0.011396, -0.012805)),
    4: (3.587895, (-0.05317, 0.104419, 0.027454), (0.025853, 0.019552, 0.028323, 0.007796, -0.001332, 0.008641)),
    5: (1.225946, (-0.011953, 0.041065, -0.038437), (0.035549, 0.029474, 0.008627, -0.002117, -0.004037, 0.000229)),
    6: (1.666555, (0.060149, -0.014117, -0.010517), (0.001964, 0.004354, 0.005433, 0.000109, -0.001158, 0.000341)),
    7: (0.735522, (0.010517, -0.004252, 0.061597), (0.012516, 0.010027, 0.004815, -0.000428, -0.001196, -0.000741)),
}

# ---------------------------------------------------------------------------------------------------
# Geometry (our estimate of the real links' envelope). Radii: ~6 cm for links 1-4, ~5 cm for the wrist.
# Each shape is both a collision and a visual element; "joint" cylinders are the motor housings and get
# dark end caps in the visual so the model reads as a Panda (white shells, dark joint caps).
WHITE = (0.93, 0.93, 0.93, 1.0)
DARK = (0.18, 0.18, 0.20, 1.0)
GREY = (0.55, 0.55, 0.58, 1.0)


def capsule(name, p0, p1, radius, color=WHITE):
    """A capsule whose segment runs from p0 to p1 (link frame)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return dict(name=name, kind="capsule", center=(p0 + p1) / 2, axis=p1 - p0,
                radius=radius, length=float(np.linalg.norm(p1 - p0)), color=color)


def cylinder(name, center, axis, radius, length, color=WHITE, joint=False):
    return dict(name=name, kind="cylinder", center=np.asarray(center, float), axis=np.asarray(axis, float),
                radius=radius, length=length, color=color, joint=joint)


def box(name, center, size, color=WHITE):
    return dict(name=name, kind="box", center=np.asarray(center, float), size=size, color=color)


R14, R57 = 0.06, 0.05
X, Y, Z = (1, 0, 0), (0, 1, 0), (0, 0, 1)

# Where the next joint sits in each link frame (from the DH table): joint 2 at link 1's origin along y1;
# joint 3 0.316 m along -y2; joint 4 at x3 = 0.0825 along -y3; joint 5 at (-0.0825, 0.384) along y4;
# joint 6 at link 5's origin along -y5; joint 7 at x6 = 0.088 along -y6; the flange at z7 = 0.107.
# Housings shared by two links (same axis, so a turn of the joint does not move them) are put on one.
ARM_SHAPES = {
    0: [cylinder("base", (0, 0, 0.07), Z, 0.075, 0.14),
        box("base_rear", (-0.075, 0, 0.05), (0.12, 0.11, 0.10))],
    1: [capsule("column", (0, 0, -0.19), (0, 0, -0.06), R14),
        cylinder("joint2", (0, 0, 0), Y, R14, 0.12, joint=True)],
    2: [capsule("upper_arm_lower", (0, -0.06, 0), (0, -0.19, 0), R14)],
    # The upper arm stops 1.5 cm below the elbow axis so the straight arm (q4 = -0.07) is collision free.
    3: [capsule("upper_arm_upper", (0, 0, -0.13), (0, 0, -0.015), R14),
        cylinder("joint4", (0.0825, 0, 0), Y, R14, 0.12, joint=True)],
    4: [capsule("elbow", (0, 0, 0), (-0.0825, 0.10, 0), R14)],
    # The forearm is slim near the wrist on the side the hand folds into (q6 near 0 puts link 7 at
    # x5 = 0.088 alongside it), so only a thin web reaches the wrist, offset to +y5.
    5: [capsule("forearm", (0, 0, -0.28), (0, 0, -0.17), 0.055),
        capsule("forearm_web", (0, 0.07, -0.17), (0, 0.07, -0.04), 0.03)],
    6: [cylinder("joint6", (0, 0, -0.01), Z, R57, 0.12, joint=True),
        capsule("wrist", (0, 0, 0), (0.088, 0, 0), 0.045),
        cylinder("joint7", (0.088, -0.005, 0), Y, R57, 0.09, joint=True)],
    7: [cylinder("flange", (0, 0, 0.08), Z, 0.045, 0.054),
        cylinder("flange_plate", (0, 0, 0.1045), Z, 0.0315, 0.005, color=DARK)],
}

# ---------------------------------------------------------------------------------------------------
# Hand (Franka Hand). Published: mass 0.73 kg, stroke 2 x 40 mm, continuous grip force 70 N, flange-to-
# TCP 0.1034 m, finger joints 0.0584 m from the flange. The shapes and the hand's inertia are estimates.
HAND_MASS = 0.73
HAND_HOUSING = (0.063, 0.204, 0.0584)  # x, y, z extent of the box from the flange to the finger base
FINGER_BASE_Z = 0.0584
TCP_Z = 0.1034
FINGER_STROKE = 0.04  # m per finger, so the opening q1 + q2 is 0 .. 0.08 m
FINGER_EFFORT = 70.0  # N
FINGER_VELOCITY = 0.1  # m/s, estimate; Drake does not enforce it in simulation, planners may read it
FINGER_MASS = 0.015
# Reflected inertia of the finger drive (kg, equivalent mass), an estimate like the arm's: a 15 g finger
# under an explicit PD controller is unstable at a 5 ms step; with 0.5 kg it is not.
FINGER_REFLECTED_MASS = 0.5
PAD = (0.02, 0.008, 0.04)  # x (width), y (thickness), z (length) of each fingertip pad
PAD_Z = (0.015, 0.055)  # pad extent along z in the finger frame (finger frame origin = finger base)
FINGER_BODY = (0.02, 0.012, 0.055)  # the rigid finger behind its pad
PAD_MODULUS = 5e6  # Pa
PAD_MU = 1.0


# ---------------------------------------------------------------------------------------------------
# XML helpers


def num(x: float) -> str:
    """Compact, deterministic number formatting (and no '-0')."""
    s = f"{float(x):.10g}"
    return "0" if s in ("-0", "0") else s


def nums(v) -> str:
    return " ".join(num(x) for x in v)


def rpy_z_to(axis) -> tuple[float, float, float]:
    """Roll-pitch-yaw (SDF: R = Rz(yaw) Ry(pitch) Rx(roll)) that turns +z onto `axis`."""
    d = np.asarray(axis, float)
    d = d / np.linalg.norm(d)
    pitch = math.acos(max(-1.0, min(1.0, d[2])))
    yaw = math.atan2(d[1], d[0]) if abs(d[2]) < 1 - 1e-12 else 0.0
    return (0.0, pitch, yaw)


def pose(xyz, rpy=(0, 0, 0), relative_to=None) -> str:
    attr = f' relative_to="{relative_to}"' if relative_to else ""
    return f"<pose{attr}>{nums(xyz)} {nums(rpy)}</pose>"


def geometry_xml(shape) -> str:
    if shape["kind"] == "box":
        return f"<box><size>{nums(shape['size'])}</size></box>"
    if shape["kind"] == "sphere":
        return f"<sphere><radius>{num(shape['radius'])}</radius></sphere>"
    return (f"<{shape['kind']}><radius>{num(shape['radius'])}</radius>"
            f"<length>{num(shape['length'])}</length></{shape['kind']}>")


def shape_pose(shape) -> str:
    rpy = (0, 0, 0) if shape["kind"] == "box" else rpy_z_to(shape["axis"])
    return pose(shape["center"], rpy)


def material(color) -> str:
    return f"<material><diffuse>{nums(color)}</diffuse></material>"


def collision_xml(shape, ind: str, proximity: str = "") -> str:
    return (f"{ind}<collision name=\"{shape['name']}\">\n"
            f"{ind}  {shape_pose(shape)}\n"
            f"{ind}  <geometry>{geometry_xml(shape)}</geometry>\n"
            f"{proximity}"
            f"{ind}</collision>\n")


def visual_xml(shape, ind: str) -> str:
    out = (f"{ind}<visual name=\"{shape['name']}\">\n"
           f"{ind}  {shape_pose(shape)}\n"
           f"{ind}  <geometry>{geometry_xml(shape)}</geometry>\n"
           f"{ind}  {material(shape['color'])}\n"
           f"{ind}</visual>\n")
    if shape.get("joint"):
        # Dark caps slightly proud of both ends of a motor housing.
        axis = shape["axis"] / np.linalg.norm(shape["axis"])
        for sign, tag in ((1, "a"), (-1, "b")):
            cap = cylinder(f"{shape['name']}_cap_{tag}", shape["center"] + sign * axis * (shape["length"] / 2),
                           axis, 0.85 * shape["radius"], 0.006, color=DARK)
            out += visual_xml(cap, ind)
    return out


def inertial_xml(mass, com, inertia, ind: str) -> str:
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    return (f"{ind}<inertial>\n"
            f"{ind}  {pose(com)}\n"
            f"{ind}  <mass>{num(mass)}</mass>\n"
            f"{ind}  <inertia><ixx>{num(ixx)}</ixx><iyy>{num(iyy)}</iyy><izz>{num(izz)}</izz>"
            f"<ixy>{num(ixy)}</ixy><ixz>{num(ixz)}</ixz><iyz>{num(iyz)}</iyz></inertia>\n"
            f"{ind}</inertial>\n")


def box_inertia(mass, size):
    """Principal moments of a uniform box, as (Ixx, Iyy, Izz, 0, 0, 0)."""
    x, y, z = size
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12, 0.0, 0.0, 0.0)


HEADER = ('<?xml version="1.0"?>\n'
          '<!-- Generated by models/panda/make_panda.py; edit that script, not this file. -->\n'
          '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n')


# ---------------------------------------------------------------------------------------------------
# Arm


def link_pose_in_parent(i: int):
    """Pose of link i+1's frame in link i's frame at q = 0: TransX(a) RotX(alpha) TransZ(d)."""
    a, d, alpha = DH_A[i], DH_D[i], DH_ALPHA[i]
    return (a, -d * math.sin(alpha), d * math.cos(alpha)), (alpha, 0.0, 0.0)


def arm_sdf() -> str:
    out = [HEADER, '  <model name="panda">\n']
    for i in range(8):
        name = f"panda_link{i}"
        out.append(f'    <link name="{name}">\n')
        if i > 0:
            xyz, rpy = link_pose_in_parent(i - 1)
            out.append(f"      {pose(xyz, rpy, relative_to=f'panda_link{i - 1}')}\n")
        out.append(inertial_xml(*LINK_MASS_PROPERTIES[i], "      "))
        for shape in ARM_SHAPES[i]:
            out.append(collision_xml(shape, "      "))
            out.append(visual_xml(shape, "      "))
        out.append("    </link>\n")
        if i > 0:
            j = i - 1
            out.append(
                f'    <joint name="panda_joint{i}" type="revolute">\n'
                f"      <parent>panda_link{i - 1}</parent>\n"
                f"      <child>{name}</child>\n"
                # Reflected motor inertia (see REFLECTED_INERTIA above for why and where it comes from).
                f"      <drake:rotor_inertia>{num(REFLECTED_INERTIA[j])}</drake:rotor_inertia>\n"
                f"      <drake:gear_ratio>1</drake:gear_ratio>\n"
                f"      <axis>\n"
                f"        <xyz>0 0 1</xyz>\n"
                f"        <limit>\n"
                f"          <lower>{num(Q_MIN[j])}</lower>\n"
                f"          <upper>{num(Q_MAX[j])}</upper>\n"
                # A positive effort makes Drake's parser add a JointActuator with this torque limit.
                f"          <effort>{num(TAU_MAX[j])}</effort>\n"
                f"          <velocity>{num(V_MAX[j])}</velocity>\n"
                f"          <drake:acceleration>{num(A_MAX[j])}</drake:acceleration>\n"
                f"        </limit>\n"
                f"        <dynamics><damping>{num(JOINT_DAMPING)}</damping></dynamics>\n"
                f"      </axis>\n"
                f"    </joint>\n")
    out.append(
        '    <!-- The flange (Franka\'s "link 8"); the hand is welded here with RotZ(-pi/4). -->\n'
        '    <frame name="panda_link8" attached_to="panda_link7">\n'
        f"      {pose((0, 0, FLANGE_D), relative_to='panda_link7')}\n"
        "    </frame>\n")
    out.append("  </model>\n</sdf>\n")
    return "".join(out)


# ---------------------------------------------------------------------------------------------------
# Hand


def proximity_rigid_point(mu: float, ind: str) -> str:
    return (f"{ind}  <drake:proximity_properties>\n"
            f"{ind}    <drake:mu_dynamic>{num(mu)}</drake:mu_dynamic>\n"
            f"{ind}    <drake:mu_static>{num(mu)}</drake:mu_static>\n"
            f"{ind}  </drake:proximity_properties>\n")


def proximity_compliant(modulus: float, mu: float, ind: str) -> str:
    return (f"{ind}  <drake:proximity_properties>\n"
            f"{ind}    <drake:compliant_hydroelastic/>\n"
            f"{ind}    <drake:hydroelastic_modulus>{num(modulus)}</drake:hydroelastic_modulus>\n"
            f"{ind}    <drake:mu_dynamic>{num(mu)}</drake:mu_dynamic>\n"
            f"{ind}    <drake:mu_static>{num(mu)}</drake:mu_static>\n"
            f"{ind}  </drake:proximity_properties>\n")


def finger_xml(side: str, sign: int) -> str:
    """One finger. Its frame is at the finger base on the hand's centre line when closed (q = 0); the
    pad's inner face lies in the finger frame's y = 0 plane, so each pad face sits at y = +-q in the hand
    frame and the opening between the pads is exactly q1 + q2."""
    name = f"panda_{side}finger"
    ind = "      "
    pad_len = PAD_Z[1] - PAD_Z[0]
    pad = box("pad", (0, sign * PAD[1] / 2, (PAD_Z[0] + PAD_Z[1]) / 2), (PAD[0], PAD[1], pad_len), color=DARK)
    body = box("finger", (0, sign * (PAD[1] + FINGER_BODY[1] / 2), FINGER_BODY[2] / 2), FINGER_BODY, color=GREY)
    joint_index = 1 if sign > 0 else 2
    return (
        f'    <link name="{name}">\n'
        f"      {pose((0, 0, FINGER_BASE_Z), relative_to='panda_hand')}\n"
        + inertial_xml(FINGER_MASS, (0, sign * 0.01, 0.03), box_inertia(FINGER_MASS, (0.02, 0.02, 0.055)), ind)
        + collision_xml(pad, ind, proximity_compliant(PAD_MODULUS, PAD_MU, ind))
        + visual_xml(pad, ind)
        + collision_xml(body, ind, proximity_rigid_point(PAD_MU, ind))
        + visual_xml(body, ind)
        + "    </link>\n"
        f'    <joint name="panda_finger_joint{joint_index}" type="prismatic">\n'
        "      <parent>panda_hand</parent>\n"
        f"      <child>{name}</child>\n"
        f"      <drake:rotor_inertia>{num(FINGER_REFLECTED_MASS)}</drake:rotor_inertia>\n"
        "      <drake:gear_ratio>1</drake:gear_ratio>\n"
        "      <axis>\n"
        f"        <xyz>0 {sign} 0</xyz>\n"
        "        <limit>\n"
        "          <lower>0</lower>\n"
        f"          <upper>{num(FINGER_STROKE)}</upper>\n"
        f"          <effort>{num(FINGER_EFFORT)}</effort>\n"
        f"          <velocity>{num(FINGER_VELOCITY)}</velocity>\n"
        "        </limit>\n"
        "      </axis>\n"
        "    </joint>\n")


def hand_sdf() -> str:
    ind = "      "
    hx, hy, hz = HAND_HOUSING
    housing = box("housing", (0, 0, hz / 2), HAND_HOUSING)
    # Visual only: dark bands on the housing's sides, where the real hand has its grey side covers.
    bands = [box(f"side_{t}", (0, s * (hy / 2 + 0.001), hz / 2), (hx * 0.8, 0.002, hz * 0.8), color=GREY)
             for s, t in ((1, "left"), (-1, "right"))]
    out = [HEADER,
           "  <!-- Franka Hand. Weld panda_hand to the arm's panda_link8 with X_link8_hand = RotZ(-pi/4)\n"
           "       (rpy 0 0 -0.785398); the station does this. Hand frame: z = approach, fingers along +-y. -->\n"
           '  <model name="panda_hand">\n'
           '    <link name="panda_hand">\n'
           + inertial_xml(HAND_MASS, (0, 0, 0.03), box_inertia(HAND_MASS, (hx, hy, 0.06)), ind)
           # Point contact (no hydroelastic properties): the housing only needs to collide, not grip.
           + collision_xml(housing, ind, proximity_rigid_point(0.5, ind))
           + visual_xml(housing, ind)
           + "".join(visual_xml(b, ind) for b in bands)
           + "    </link>\n"
           "    <!-- The Franka TCP: between the fingertips, 0.1034 m along the hand's z axis. -->\n"
           '    <frame name="tcp" attached_to="panda_hand">\n'
           f"      {pose((0, 0, TCP_Z), relative_to='panda_hand')}\n"
           "    </frame>\n"]
    out.append(finger_xml("left", +1))
    out.append(finger_xml("right", -1))
    out.append(
        "    <!-- The joint limits (q >= 0) already keep the pads apart; without this filter the pads\n"
        "         press on each other whenever the hand closes on nothing. -->\n"
        '    <drake:collision_filter_group name="fingers">\n'
        "      <drake:member>panda_leftfinger</drake:member>\n"
        "      <drake:member>panda_rightfinger</drake:member>\n"
        "      <drake:ignored_collision_filter_group>fingers</drake:ignored_collision_filter_group>\n"
        "    </drake:collision_filter_group>\n"
        "  </model>\n</sdf>\n")
    return "".join(out)


OUTPUTS = {"panda_arm.sdf": arm_sdf, "panda_hand.sdf": hand_sdf}


def main() -> None:
    for filename, make in OUTPUTS.items():
        (HERE / filename).write_text(make())
        print(f"wrote {HERE / filename}")


if __name__ == "__main__":
    main()
