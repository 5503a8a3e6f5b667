# The rest of the FEM 90° seed gap (docs/fem.md "The penalty and the viscous length over
# microstructures"): at the 0.75 µm seed, two single-run experiments of 2026-12-24 repeated at
# the four other layer offsets of campaigns/fem-seed-offsets.yaml (offset 0 is in that
# section): the cohesive penalty κ = 37.5, which holds K = κ·E/l_element at its 1 µm value,
# and the quadratic bulk viscosity b2 = 1.6, which holds b2·ℓ at its 1 µm value. Pair each
# with the same offset of fem-seed-offsets. About 100 minutes with --jobs 2 on two cores.
version: 1
name: fem-seed-gap-2d
description: "2D FEM at θ = 90°, seed 0.75 µm: penalty κ = 37.5 and bulk-viscous b2 = 1.6 at layer offsets 2.5, 5, 7.5, 10 µm"
base:
  version: 1
  dimension: 2
  method: {kind: fem, seed_um: 0.75}
  workpiece: {fibre_orientation_deg: 90}
execution: {jobs: 2, threads_per_case: 1}
sweep:
  cases:
    - {label: kappa37.5-off2.5, materials.interface.penalty_kappa: 37.5, workpiece.layer_offset_um: 2.5}
    - {label: b2-1.6-off2.5, method.bulk_viscosity.quadratic: 1.6, workpiece.layer_offset_um: 2.5}
    - {label: kappa37.5-off5, materials.interface.penalty_kappa: 37.5, workpiece.layer_offset_um: 5.0}
    - {label: b2-1.6-off5, method.bulk_viscosity.quadratic: 1.6, workpiece.layer_offset_um: 5.0}
    - {label: kappa37.5-off7.5, materials.interface.penalty_kappa: 37.5, workpiece.layer_offset_um: 7.5}
    - {label: b2-1.6-off7.5, method.bulk_viscosity.quadratic: 1.6, workpiece.layer_offset_um: 7.5}
    - {label: kappa37.5-off10, materials.interface.penalty_kappa: 37.5, workpiece.layer_offset_um: 10.0}
    - {label: b2-1.6-off10, method.bulk_viscosity.quadratic: 1.6, workpiece.layer_offset_um: 10.0}
