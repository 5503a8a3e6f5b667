# expect: method.cfl
version: 1
method:
  kind: sph
  cfl: 1.5
