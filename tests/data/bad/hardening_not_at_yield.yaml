# expect: materials.matrix.hardening[0], materials.matrix.yield_MPa
version: 1
materials:
  matrix:
    hardening: [[0.0, 80.0], [0.1, 100.0], [0.32, 120.0]]
