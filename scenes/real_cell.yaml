# The real cell (docs/hardware.md): Panda + Franka Hand through drake-franka-driver over LCM, the wrist D415
# through pyrealsense2. The objects section does not apply (the bin holds what it holds); the camera's
# extrinsic is the hand-eye calibration (picking-cli calibrate), the mode a D415 mode.
name: real_cell
camera:
  width: 424
  height: 240
  extrinsic: {xyz: [0.065, 0.0, 0.04], rpy_deg: [0.0, 0.0, 90.0]}
hardware:
  lcm_url: "udpm://239.241.129.92:20185?ttl=0"
  control_mode: position
  control_period: 0.01
  workspace: {low: [-0.25, -0.35, 0.0], high: [0.80, 0.80, 0.95]}
  max_speed: 0.5  # start slow on a real arm; the simulation's diff-IK allows 1.0
  status_timeout: 0.05
  confirm_first_motion: true
  camera: {serial: "", fps: 30}
