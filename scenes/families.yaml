# Fixed test case: one object of every family, spread over the bin floor.
name: families
objects:
  placement: listed
  listed:
    - {family: cube, size: [0.04], position: [-0.07, -0.12, 0.021]}
    - {family: rod, size: [0.025, 0.10], position: [0.07, -0.12, 0.013]}
    - {family: can, size: [0.025, 0.08], position: [-0.07, 0.0, 0.041]}
    - {family: elongated_box, size: [0.03, 0.05, 0.10], position: [0.07, 0.0, 0.016], rpy_deg: [0, 90, 0]}
    - {family: ball, size: [0.025], position: [-0.07, 0.12, 0.026]}
    - {family: tube, size: [0.012, 0.12], position: [0.07, 0.12, 0.013], rpy_deg: [90, 0, 0]}
