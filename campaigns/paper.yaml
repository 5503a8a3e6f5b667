# The paper's 3D set-up: cylindrical fibres, a half-fibre strip across the width with
# symmetry planes, SPH and FEM micro zones, θ = 0, 45, 90, 135°. It runs once the 3D methods
# exist. At the paper's 60 % fibre fraction the square packing leaves 1.08 µm between fibres,
# so the spacing / seed must be <= 0.54 µm (docs/config.md, "Cross-field rules"): 0.5 µm here,
# given as whole method blocks (a method.kind switch alone would reset the seed to 1 µm).
version: 1
name: paper-3d
description: "3D half-fibre strip, θ = 0/45/90/135°, SPH and FEM at 0.5 µm"
base:
  version: 1
  dimension: 3
  method:
    kind: sph
    spacing_um: 0.5
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 45, 90, 135]
  cases:
    - label: sph
      method: {kind: sph, spacing_um: 0.5}
    - label: fem
      method: {kind: fem, seed_um: 0.5}
