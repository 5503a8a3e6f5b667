# expect: materials.matrix.hardening[2]
version: 1
materials:
  matrix:
    hardening: [[0.0, 74.7], [0.1, 100.0], [0.2, 95.0], [0.32, 120.0]]
