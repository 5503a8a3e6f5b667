# expect: workpiece.fibre_volume_fraction, method.spacing_um
version: 1
workpiece:
  fibre_volume_fraction: 0.7
method:
  kind: sph
  spacing_um: 1.8
