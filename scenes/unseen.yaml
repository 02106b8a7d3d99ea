# Unseen objects (paper, ablation U) in the randomized bin: cans, elongated boxes, balls and tubes.
name: unseen
objects:
  placement: random
  count: [4, 4]
  families: [can, elongated_box, ball, tube]
  pool_per_family: 4
