# The paper's 2D comparison: SPH and FEM micro zones, plane strain, at the four fibre
# orientations of the paper (θ = 0, 45, 90, 135°), everything else at the paper's values
# (Table 1, Table 2; derived cut length and micro-zone depth per θ: docs/config.md).
# Run: cfrpcut campaign campaigns/paper-2d.yaml --jobs 2   (then: cfrpcut report results/paper-2d)
version: 1
name: paper-2d
description: "2D plane strain, θ = 0/45/90/135°, SPH (1 µm spacing) and FEM (1 µm seed)"
base:
  version: 1
  dimension: 2
  method:
    kind: sph
    spacing_um: 1.0
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 45, 90, 135]
    # switching method.kind replaces the whole method block: FEM starts from its own
    # defaults (seed_um 1.0, cfl 0.8, hourglass, bulk viscosity)
    method.kind: [sph, fem]
