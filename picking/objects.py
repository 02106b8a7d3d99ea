"""Object families: shapes, size ranges, mass and friction, and their SDF descriptions.

The training set is cubes and rods, the unseen set cans, elongated boxes, balls and tubes (paper,
Evaluation results). Every object is graspable by the 8 cm Franka Hand across its smallest dimension.
Objects are compliant hydroelastic bodies (modulus ~1e6 Pa), the setting that held every grasp in the
measurements of ../shared/notes/drake-facts.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class ObjectFamily:
    name: str
    shape: str  # "box", "cylinder" or "sphere"
    dims: tuple[str, ...]  # names of the size parameters, in metres
    low: tuple[float, ...]
    high: tuple[float, ...]
    density: float  # kg/m^3
    friction: float
    color: tuple[float, float, float, float]
    split: str  # "train" or "unseen"

    def box_size(self, size: np.ndarray) -> tuple[float, float, float]:
        """Full extents of the box shape for these size parameters."""
        if self.name == "cube":
            return (size[0], size[0], size[0])
        if self.name == "rod":
            return (size[1], size[0], size[0])  # long along x
        return (size[0], size[1], size[2])

    def half_extent(self, size: np.ndarray) -> float:
        """Radius of a sphere that bounds the object (for spawning without overlap)."""
        if self.shape == "box":
            return 0.5 * float(np.linalg.norm(self.box_size(size)))
        if self.shape == "cylinder":
            return float(np.hypot(size[0], size[1] / 2))
        return float(size[0])

    def volume(self, size: np.ndarray) -> float:
        if self.shape == "box":
            return float(np.prod(self.box_size(size)))
        if self.shape == "cylinder":
            return float(np.pi * size[0] ** 2 * size[1])
        return float(4 / 3 * np.pi * size[0] ** 3)


FAMILIES: dict[str, ObjectFamily] = {f.name: f for f in (
    ObjectFamily("cube", "box", ("edge",), (0.03,), (0.05,), 500.0, 0.8, (0.85, 0.2, 0.2, 1.0), "train"),
    ObjectFamily("rod", "box", ("thickness", "length"), (0.02, 0.08), (0.03, 0.14), 500.0, 0.8,
                 (0.2, 0.7, 0.25, 1.0), "train"),
    ObjectFamily("can", "cylinder", ("radius", "length"), (0.02, 0.06), (0.03, 0.10), 400.0, 0.7,
                 (0.9, 0.75, 0.1, 1.0), "unseen"),
    ObjectFamily("elongated_box", "box", ("x", "y", "z"), (0.025, 0.04, 0.08), (0.04, 0.06, 0.12), 400.0, 0.8,
                 (0.2, 0.35, 0.9, 1.0), "unseen"),
    ObjectFamily("ball", "sphere", ("radius",), (0.02,), (0.03,), 400.0, 0.8, (0.95, 0.5, 0.1, 1.0), "unseen"),
    ObjectFamily("tube", "cylinder", ("radius", "length"), (0.01, 0.10), (0.015, 0.15), 400.0, 0.7,
                 (0.6, 0.2, 0.8, 1.0), "unseen"),
)}
TRAINING_FAMILIES = tuple(n for n, f in FAMILIES.items() if f.split == "train")
UNSEEN_FAMILIES = tuple(n for n, f in FAMILIES.items() if f.split == "unseen")

# A grasp succeeds when the fingers stay apart by more than this after the lift: slightly below the
# smallest size of any object (2 cm rods and tubes), minus the finger pads' compression (paper, Grasp).
GRASP_SUCCESS_WIDTH = 0.015


def _inertia(family: ObjectFamily, size: np.ndarray, mass: float) -> tuple[float, float, float]:
    if family.shape == "box":
        x, y, z = family.box_size(size)
        return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)
    if family.shape == "cylinder":
        r, length = size[0], size[1]
        i_side = mass * (3 * r * r + length * length) / 12
        return (i_side, i_side, mass * r * r / 2)
    i = 2 / 5 * mass * size[0] ** 2
    return (i, i, i)


def _geometry(family: ObjectFamily, size: np.ndarray) -> str:
    if family.shape == "box":
        return "<box><size>{:.5f} {:.5f} {:.5f}</size></box>".format(*family.box_size(size))
    if family.shape == "cylinder":
        return f"<cylinder><radius>{size[0]:.5f}</radius><length>{size[1]:.5f}</length></cylinder>"
    return f"<sphere><radius>{size[0]:.5f}</radius></sphere>"


def object_sdf(model_name: str, family: ObjectFamily, size: np.ndarray) -> str:
    """An SDF model of one object: a single compliant-hydroelastic body named ``body``."""
    size = np.asarray(size, dtype=float)
    mass = family.density * family.volume(size)
    ixx, iyy, izz = _inertia(family, size, mass)
    geometry = _geometry(family, size)
    # Curved shapes need a mesh resolution for their hydroelastic field; boxes do not.
    hint = "" if family.shape == "box" else "<drake:mesh_resolution_hint>0.01</drake:mesh_resolution_hint>"
    r, g, b, a = family.color
    return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{model_name}">
    <link name="body">
      <inertial>
        <mass>{mass:.6f}</mass>
        <inertia><ixx>{ixx:.3e}</ixx><iyy>{iyy:.3e}</iyy><izz>{izz:.3e}</izz>
                 <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <collision name="collision">
        <geometry>{geometry}</geometry>
        <drake:proximity_properties>
          <drake:compliant_hydroelastic/>
          <drake:hydroelastic_modulus>1e6</drake:hydroelastic_modulus>
          {hint}
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
          <drake:mu_dynamic>{family.friction}</drake:mu_dynamic>
          <drake:mu_static>{family.friction}</drake:mu_static>
        </drake:proximity_properties>
      </collision>
      <visual name="visual">
        <geometry>{geometry}</geometry>
        <material><diffuse>{r} {g} {b} {a}</diffuse></material>
      </visual>
    </link>
  </model>
</sdf>
"""
