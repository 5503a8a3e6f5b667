# A fibre band at the FEM 90° seed gap (docs/fem.md "A fibre band"): a fibre element smaller
# than 1 µm softens past its max-principal criterion and is deleted at 1 µm/√area × its
# failure index (damage.fem.fibre_band_um), so the fibre releases per unit crack what the
# 1 µm mesh releases. At the 0.75 µm seed over the five layer offsets of
# campaigns/fem-seed-offsets.yaml with every length held at 1 µm (the matrix crack band and
# the cohesive penalty length of campaigns/fem-seed-fixed.yaml as well), and over the same
# five with the fibre band alone. The 1 µm cases of fem-seed-offsets are the
# reference; the 1 µm mesh's fibre elements are 0.97 µm (√area), so the band is not quite
# off there (k = 1.03), and one 1 µm case with all three measures what that changes. Two
# 0.5 µm cases with all three, at the offsets of the 0.5 µm cases of fem-seed-fixed. About
# 30 min a 0.75 µm case and 90 min a 0.5 µm case on one thread beside another.
version: 1
name: fem-fibre-band-2d
description: "2D FEM at θ = 90°, seed 0.75 µm: the fibre band at 1 µm, alone and with the matrix band and penalty length, layer offsets 0-10 µm, one 1 µm reference, two 0.5 µm cases"
base:
  version: 1
  dimension: 2
  method: {kind: fem, seed_um: 0.75}
  workpiece: {fibre_orientation_deg: 90}
  damage: {fem: {fibre_band_um: 1.0}}
execution: {jobs: 2, threads_per_case: 1}
sweep:
  cases:
    - {label: all-off0, workpiece.layer_offset_um: 0.0, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
    - {label: fibre-off0, workpiece.layer_offset_um: 0.0}
    - {label: all-off2.5, workpiece.layer_offset_um: 2.5, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
    - {label: fibre-off2.5, workpiece.layer_offset_um: 2.5}
    - {label: s1-all-off0, method.seed_um: 1.0, workpiece.layer_offset_um: 0.0, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
    - {label: all-off5, workpiece.layer_offset_um: 5.0, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
    - {label: all-off7.5, workpiece.layer_offset_um: 7.5, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
    - {label: all-off10, workpiece.layer_offset_um: 10.0, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
    - {label: fibre-off5, workpiece.layer_offset_um: 5.0}
    - {label: fibre-off7.5, workpiece.layer_offset_um: 7.5}
    - {label: fibre-off10, workpiece.layer_offset_um: 10.0}
    - {label: s0.5-all-off0, method.seed_um: 0.5, workpiece.layer_offset_um: 0.0, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
    - {label: s0.5-all-off2.5, method.seed_um: 0.5, workpiece.layer_offset_um: 2.5, damage.fem.crack_band_um: 1.0, materials.interface.penalty_length_um: 1.0}
