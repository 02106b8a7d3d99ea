# Fixed test case: a 4 cm cube in each of the four corners, 1 mm from both walls.
name: cubes_in_corners
objects:
  placement: listed
  listed:
    - {family: cube, size: [0.04], position: [0.129, 0.179, 0.021], rpy_deg: [0, 0, 0]}
    - {family: cube, size: [0.04], position: [-0.129, 0.179, 0.021], rpy_deg: [0, 0, 0]}
    - {family: cube, size: [0.04], position: [0.129, -0.179, 0.021], rpy_deg: [0, 0, 0]}
    - {family: cube, size: [0.04], position: [-0.129, -0.179, 0.021], rpy_deg: [0, 0, 0]}
