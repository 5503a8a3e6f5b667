# Speed against error of the 2D FEM at θ = 0° and 90° (the angles whose Fc is steady at 1 µm):
# the seed of campaigns/convergence.yaml's resolution sweep without its 0.5 µm point (about
# 8 × the 1 µm cost), at the default effective speed (25 m/s). The report measures each
# case's Fc against the 0.75 µm case of its θ (speed_vs_error.csv, plots/speed_vs_error.png).
# About 25 minutes with --jobs 2 on two cores (docs/performance.md "FEM speed against error").
version: 1
name: fem-resolution-2d
description: "2D FEM seed sweep 2, 1.5, 1, 0.75 µm at θ = 0 and 90°"
base:
  version: 1
  dimension: 2
  method: {kind: fem}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 90]
    method.seed_um: [2.0, 1.5, 1.0, 0.75]
