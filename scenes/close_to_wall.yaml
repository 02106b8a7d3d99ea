# Close-to-wall bin (paper, Experimental setup): 4 training objects spawned in a band along the walls.
name: close_to_wall
objects:
  placement: close_to_wall
  count: [4, 4]
  families: [cube, rod]
  wall_band: 0.05
  drop_height: [0.01, 0.05]
