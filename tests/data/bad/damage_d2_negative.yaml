# expect: damage.sph.d2
version: 1
damage:
  sph:
    d2: -0.2
