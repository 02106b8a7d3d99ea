# Randomized bin (paper, Experimental setup): 4 training objects dropped from random poses above the
# source bin. Also the training scene, with 1-4 objects (see train.yaml). Every field not set here has its
# documented default (scenes/README.md).
name: random
objects:
  placement: random
  count: [4, 4]
  families: [cube, rod]
