# How much of the 2D FEM's seed dependence at θ = 90° (docs/fem.md "Why the 90° forces fall
# with the seed") stands out of the scatter between microstructures: the shipped 90° physics
# at the 1 µm and 0.75 µm seeds, each with the fibre layers shifted along their normal by
# 0, 2.5, 5, 7.5 and 10 µm (workpiece.layer_offset_um; the layer period is 12.5 µm, so the
# five offsets sample it evenly). The report's ensemble.csv gives each seed's mean over the
# offsets with the standard error from their spread. About an hour with --jobs 2 on two
# cores (2026-12-24).
version: 1
name: fem-seed-offsets-2d
description: "2D FEM at θ = 90°, seed 0.75 and 1 µm × layer offset 0, 2.5, 5, 7.5, 10 µm"
base:
  version: 1
  dimension: 2
  method: {kind: fem}
  workpiece: {fibre_orientation_deg: 90}
sweep:
  grid:
    method.seed_um: [0.75, 1.0]  # the costlier first: two workers finish together
    workpiece.layer_offset_um: [0.0, 2.5, 5.0, 7.5, 10.0]
