# expect: workpiece.ahead_um
version: 1
tool:
  edge_radius_um: 8
  flank_face_length_um: 60
workpiece:
  ahead_um: 6
