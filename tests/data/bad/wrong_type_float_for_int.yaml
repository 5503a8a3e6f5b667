# expect: output.n_frames
version: 1
output:
  n_frames: 2.5
