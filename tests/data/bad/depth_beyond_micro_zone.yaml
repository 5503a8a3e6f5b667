# expect: workpiece.micro_zone_depth_um, cut.depth_um
version: 1
cut:
  depth_um: 15
workpiece:
  micro_zone_depth_um: 12
