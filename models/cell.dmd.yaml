# The picking cell as Drake model directives: table, Panda with its hand, and two bins.
# The wrist D415 is welded by picking/cell.py, because its pose (the hand-eye extrinsic) comes from the
# scene. World frame = the Panda's base frame (panda_link0) on the table top, z up.
directives:
- add_model:
    name: table
    file: package://picking_models/table/table.sdf
- add_weld:
    parent: world
    child: table::table
    X_PC:
      translation: [0.0, 0.0, -0.01]  # table top 1 cm below the bin floor (the bins have 1 cm bottoms)
- add_model:
    name: panda
    file: package://picking_models/panda/panda_arm.sdf
- add_weld:
    parent: world
    child: panda::panda_link0
- add_model:
    name: panda_hand
    file: package://picking_models/panda/panda_hand.sdf
# Franka mounts the hand on the flange turned -45 deg about z.
- add_weld:
    parent: panda::panda_link8
    child: panda_hand::panda_hand
    X_PC:
      rotation: !Rpy { deg: [0.0, 0.0, -45.0] }
# The source bin in front of the robot, its 40 cm side along y; frame origin at the inner floor centre.
- add_model:
    name: source_bin
    file: package://picking_models/bin/bin.sdf
- add_weld:
    parent: world
    child: source_bin::bin
    X_PC:
      translation: [0.5, 0.0, 0.0]
# The place bin to the robot's left, turned so its 40 cm side runs along x.
- add_model:
    name: place_bin
    file: package://picking_models/bin/bin.sdf
- add_weld:
    parent: world
    child: place_bin::bin
    X_PC:
      translation: [0.05, 0.55, 0.0]
      rotation: !Rpy { deg: [0.0, 0.0, 90.0] }
