# expect: cut.depth_um, workpiece.micro_zone_depth_um
version: 1
name: conflict
base: {version: 1, workpiece: {micro_zone_depth_um: 30}}
sweep:
  grid:
    cut.depth_um: [10, 40]
