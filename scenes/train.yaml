# Training scene (paper, appendix Training setting): 1-4 random cubes and rods dropped into the bin.
name: train
objects:
  placement: random
  count: [1, 4]
  families: [cube, rod]
