# Fixed test case: a 4 cm cube resting against the +y wall (its centre 2.1 cm from the wall).
name: cube_at_wall
objects:
  placement: listed
  listed:
    - {family: cube, size: [0.04], position: [0.0, 0.179, 0.021], rpy_deg: [0, 0, 0]}
