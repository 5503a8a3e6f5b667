# expect: method.seed_um
version: 1
method:
  kind: sph
  seed_um: 1.0
