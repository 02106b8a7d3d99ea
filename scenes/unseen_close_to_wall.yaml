# Unseen objects (paper, ablation U) in the close-to-wall setting.
name: unseen_close_to_wall
objects:
  placement: close_to_wall
  count: [4, 4]
  families: [can, elongated_box, ball, tube]
  pool_per_family: 4
  wall_band: 0.05
  drop_height: [0.01, 0.05]
