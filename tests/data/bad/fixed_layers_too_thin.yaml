# expect: method.fixed_layers, method.h_factor
version: 1
method:
  kind: sph
  fixed_layers: 2
