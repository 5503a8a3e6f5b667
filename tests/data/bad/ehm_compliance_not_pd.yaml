# expect: materials.ehm
version: 1
materials:
  ehm:
    nu23: -0.99
    nu12: 0.99
    E2_GPa: 500
