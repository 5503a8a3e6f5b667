# expect: duplicate case
version: 1
name: twice
base: {version: 1}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 45, 0.0]
