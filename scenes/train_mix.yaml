# Training scene (ours): the settings the evaluation measures, in one mix. Each episode drops 1-6 cubes and
# rods at random or places them along the walls (half the episodes each), so wall states are as common in
# training as in the close-to-wall evaluation. Unseen families never enter training.
name: train_mix
objects:
  placement: mixed
  close_to_wall_share: 0.5
  count: [1, 6]
  families: [cube, rod]
