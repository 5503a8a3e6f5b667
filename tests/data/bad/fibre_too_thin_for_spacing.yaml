# expect: workpiece.fibre_diameter_um, method.spacing_um
version: 1
workpiece:
  fibre_diameter_um: 3.0
  fibre_volume_fraction: 0.3
method:
  kind: sph
  spacing_um: 2.0
