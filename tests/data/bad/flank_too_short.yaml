# expect: tool.flank_face_length_um
version: 1
tool:
  flank_face_length_um: 20
