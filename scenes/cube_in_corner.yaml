# Fixed test case: a 4 cm cube in the +x/+y corner (the far corner from the robot), 1 mm from both walls.
name: cube_in_corner
objects:
  placement: listed
  listed:
    - {family: cube, size: [0.04], position: [0.129, 0.179, 0.021], rpy_deg: [0, 0, 0]}
