# expect: sweep.cases[1], materials.matrix.yield
version: 1
name: nofield
base: {version: 1}
sweep:
  cases:
    - {materials.matrix.yield_MPa: 70}
    - {materials.matrix.yield: 80}
