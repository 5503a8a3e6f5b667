# expect: cut.ramp_um, cut.length_um
version: 1
cut:
  length_um: 20
  ramp_um: 25
