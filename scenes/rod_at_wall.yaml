# Fixed test case: a 2.5 x 2.5 x 10 cm rod lying along the +y wall (long axis along x, 1.5 mm gap to the wall).
name: rod_at_wall
objects:
  placement: listed
  listed:
    - {family: rod, size: [0.025, 0.10], position: [0.0, 0.186, 0.013], rpy_deg: [0, 0, 0]}
