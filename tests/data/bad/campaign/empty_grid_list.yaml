# expect: sweep.grid.tool.rake_deg
version: 1
name: nothing
base: {version: 1}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 90]
    tool.rake_deg: []
