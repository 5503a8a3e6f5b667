# expect: damage.sph.D
version: 1
damage:
  sph:
    D: 1.0
