# expect: workpiece.fibre_volume_fraction
version: 1
workpiece:
  fibre_volume_fraction: 1.0
