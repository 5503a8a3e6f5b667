# Speed against error of the 2D SPH at θ = 0° and 90° (the angles of the FEM study,
# campaigns/fem-resolution.yaml): the spacing of campaigns/convergence.yaml's resolution
# sweep without its 0.5 µm point (about 8 × the 1 µm cost), at the default effective speed
# (25 m/s). The report measures each case's Fc against the 0.75 µm case of its θ
# (speed_vs_error.csv, plots/speed_vs_error.png). The 1 µm cases are configs/sph-2d-{0,90}deg.yaml.
# About 80 minutes with --jobs 2 on two free cores (estimated from particles × steps at 1e6
# particle-steps/s per thread; 2 h 12 min with other work beside it, docs/performance.md
# "SPH speed against error").
version: 1
name: sph-resolution-2d
description: "2D SPH spacing sweep 0.75, 1, 1.5, 2 µm at θ = 0 and 90°"
base:
  version: 1
  dimension: 2
  method: {kind: sph}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 90]
    method.spacing_um: [0.75, 1.0, 1.5, 2.0]   # the costliest first: two workers finish together
