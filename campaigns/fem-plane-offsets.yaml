# The 2D FEM at θ = 0 with the fibre layers shifted by fractions of the 1 µm seed
# (workpiece.layer_offset_um): where the cutting plane meets the element rows. Before the
# plane was a node row of the mesh (2026-12-24), offset 0.46875 put it in mid-row and halved
# Fc; with it a row, the five offsets give Fc 1.55–1.73 N/mm (docs/fem.md "The cutting plane
# on a node row"). The report's ensemble.csv gives the mean over the five. About 15 minutes
# with --jobs 2 on two cores.
version: 1
name: fem-plane-offsets-2d
description: "2D FEM at θ = 0°, seed 1 µm × layer offset 0, 0.25, 0.46875, 0.5, 0.9375 µm"
base:
  version: 1
  dimension: 2
  method: {kind: fem}
  workpiece: {fibre_orientation_deg: 0}
sweep:
  grid:
    workpiece.layer_offset_um: [0.0, 0.25, 0.46875, 0.5, 0.9375]
