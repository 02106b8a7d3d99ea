# Fixed test case: a standing can (radius 2.5 cm, 8 cm tall) against the +y wall (1.5 mm gap to the wall).
name: can_at_wall
objects:
  placement: listed
  listed:
    - {family: can, size: [0.025, 0.08], position: [0.0, 0.1735, 0.041], rpy_deg: [0, 0, 0]}
