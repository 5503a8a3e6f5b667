# expect: materials.matrix.yield_MPa
version: 1
materials:
  matrix:
    yield_MPa: 130
