# expect: cut.depth_um
version: 1
cut:
  depth_um: '15'
