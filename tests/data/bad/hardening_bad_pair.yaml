# expect: materials.matrix.hardening[1]
version: 1
materials:
  matrix:
    hardening: [[0.0, 74.7], [0.1], [0.32, 120.0]]
