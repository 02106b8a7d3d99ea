# The randomized bin with the camera believed 5 mm and 2 degrees off its true mount (README, "Hand-eye
# calibration": what a wrong extrinsic costs).
name: random_miscalibrated
objects:
  placement: random
  count: [4, 4]
  families: [cube, rod]
camera:
  calibration_error: {xyz: [0.005, 0.0, 0.0], rpy_deg: [2.0, 0.0, 0.0]}
