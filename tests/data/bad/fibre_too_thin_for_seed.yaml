# expect: workpiece.fibre_diameter_um, method.seed_um
version: 1
method:
  kind: fem
  seed_um: 4.0
