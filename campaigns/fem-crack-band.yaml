# An experiment on the seed dependence of the 2D FEM at θ = 90° (docs/fem.md "Crack band"):
# campaigns/fem-resolution.yaml's finest seeds with damage.fem.crack_band_um = 1 (a matrix
# element smaller than the shipped 1 µm seed softens past its ultimate point until it has
# dissipated what a 1 µm element does). The report's resolution_order.csv says whether Fc
# converges. The 0.5 µm case (~295 000 steps) sets the time: about an hour with --jobs 2 on
# two cores (2026-12-24, with tests beside it).
version: 1
name: fem-crack-band-2d
description: "2D FEM at θ = 90°, seed 0.5, 0.75, 1 µm, matrix crack band 1 µm"
base:
  version: 1
  dimension: 2
  method: {kind: fem}
  workpiece: {fibre_orientation_deg: 90}
  damage: {fem: {crack_band_um: 1.0}}
sweep:
  grid:
    method.seed_um: [0.5, 0.75, 1.0]  # the costliest first: two workers finish together
