# Fixed test case: one 4 cm cube lying in the middle of the source bin.
name: cube_center
objects:
  placement: listed
  listed:
    - {family: cube, size: [0.04], position: [0.0, 0.0, 0.021], rpy_deg: [0, 0, 0]}
