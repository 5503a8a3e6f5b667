# expect: materials.fibre
version: 1
materials:
  fibre:
    E2_GPa: 2000
    nu12: 0.9
