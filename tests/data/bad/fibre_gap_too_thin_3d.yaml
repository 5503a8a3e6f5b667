# expect: workpiece.fibre_volume_fraction, method.seed_um
version: 1
dimension: 3
method:
  kind: fem
  seed_um: 1.0
