# expect: tool.rake_angle
version: 1
name: badbase
base:
  version: 1
  tool: {rake_angle: 20}
sweep:
  grid: {workpiece.fibre_orientation_deg: [0, 90]}
