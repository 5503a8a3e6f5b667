# expect: tool.rake_face_length_um, cut.depth_um
version: 1
tool:
  rake_face_length_um: 10
