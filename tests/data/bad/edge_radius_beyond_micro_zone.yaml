# expect: tool.edge_radius_um, workpiece.micro_zone_depth_um
version: 1
cut:
  depth_um: 5
tool:
  edge_radius_um: 12
  flank_face_length_um: 80
workpiece:
  micro_zone_depth_um: 10
