# expect: workpiece.fibre_volume_fraction
version: 1
dimension: 3
workpiece:
  fibre_volume_fraction: 0.8
method:
  kind: sph
  spacing_um: 0.25
