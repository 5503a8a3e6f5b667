# The fibre criterion read over a fixed length at θ = 90° (docs/fem.md "The fibre criterion
# over a fixed length"): a fibre element is deleted when the stress averaged over its fibre
# within 2 µm meets max(σ1/Xt, −σ3/Xc) ≥ 1 (damage.fem.fibre_failure_radius_um), instead of
# its own stress, which concentrates more under the tool edge with every refinement ("The two
# failure sites under a push"). Whether Fc and the failure site then stop depending on the
# seed: the five layer offsets of campaigns/fem-seed-offsets.yaml at 1 µm, three of them at
# 0.75 µm, one at 0.5 µm; R = 1 µm (the r1- cases) at 0.75 µm (three offsets) and 0.5 µm;
# R = 1.5 µm (r1.5-) at 1 and 0.75 µm (three offsets each). The longest cases first;
# measured: about 6 min a 1 µm case and 20 min a 0.75 µm case on one thread beside
# another, 76 min a 0.5 µm case alone on two.
version: 1
name: fem-fibre-radius-2d
description: "2D FEM at θ = 90°: the fibre criterion on the stress averaged over 2 µm (seeds 1 / 0.75 / 0.5 µm, layer offsets 0-10 µm), over 1 µm (seeds 0.75 / 0.5 µm) and over 1.5 µm (seeds 1 / 0.75 µm)"
base:
  version: 1
  dimension: 2
  method: {kind: fem, seed_um: 1.0}
  workpiece: {fibre_orientation_deg: 90}
  damage: {fem: {fibre_failure_radius_um: 2.0}}
execution: {jobs: 2, threads_per_case: 1}
sweep:
  cases:
    - {label: s0.5-off0, method.seed_um: 0.5, workpiece.layer_offset_um: 0.0}
    - {label: r1-s0.5-off0, damage.fem.fibre_failure_radius_um: 1.0, method.seed_um: 0.5, workpiece.layer_offset_um: 0.0}
    - {label: r1-s0.75-off0, damage.fem.fibre_failure_radius_um: 1.0, method.seed_um: 0.75, workpiece.layer_offset_um: 0.0}
    - {label: r1-s0.75-off5, damage.fem.fibre_failure_radius_um: 1.0, method.seed_um: 0.75, workpiece.layer_offset_um: 5.0}
    - {label: r1-s0.75-off2.5, damage.fem.fibre_failure_radius_um: 1.0, method.seed_um: 0.75, workpiece.layer_offset_um: 2.5}
    - {label: r1.5-s0.75-off0, damage.fem.fibre_failure_radius_um: 1.5, method.seed_um: 0.75, workpiece.layer_offset_um: 0.0}
    - {label: r1.5-s0.75-off2.5, damage.fem.fibre_failure_radius_um: 1.5, method.seed_um: 0.75, workpiece.layer_offset_um: 2.5}
    - {label: r1.5-s0.75-off5, damage.fem.fibre_failure_radius_um: 1.5, method.seed_um: 0.75, workpiece.layer_offset_um: 5.0}
    - {label: r1.5-s1-off0, damage.fem.fibre_failure_radius_um: 1.5, workpiece.layer_offset_um: 0.0}
    - {label: r1.5-s1-off2.5, damage.fem.fibre_failure_radius_um: 1.5, workpiece.layer_offset_um: 2.5}
    - {label: r1.5-s1-off5, damage.fem.fibre_failure_radius_um: 1.5, workpiece.layer_offset_um: 5.0}
    - {label: s0.75-off0, method.seed_um: 0.75, workpiece.layer_offset_um: 0.0}
    - {label: s0.75-off5, method.seed_um: 0.75, workpiece.layer_offset_um: 5.0}
    - {label: s0.75-off2.5, method.seed_um: 0.75, workpiece.layer_offset_um: 2.5}
    - {label: s1-off0, workpiece.layer_offset_um: 0.0}
    - {label: s1-off2.5, workpiece.layer_offset_um: 2.5}
    - {label: s1-off5, workpiece.layer_offset_um: 5.0}
    - {label: s1-off7.5, workpiece.layer_offset_um: 7.5}
    - {label: s1-off10, workpiece.layer_offset_um: 10.0}
