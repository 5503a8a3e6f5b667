# expect: materials.matrix.hardening, damage.sph.eps_pl_D
version: 1
materials:
  matrix:
    hardening: [[0.0, 74.7], [0.1, 100.0], [0.25, 120.0]]
