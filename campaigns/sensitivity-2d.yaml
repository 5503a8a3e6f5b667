# Sensitivity of the 2D forces to the assumed inputs, at θ = 0° and 90°, SPH and FEM.
# Each explicit case changes one input from the base (the paper's 2D case); the report adds
# sensitivity.csv (ΔFc, ΔFt of each change against the 'base' case at the same θ and method).
#  - ultimate stress of the matrix hardening curve ±20 % (120 MPa -> 96 / 144 MPa): the
#    default curve shape, data.matrix_hardening_table(ultimate_MPa=96 or 144), written out;
#    it starts at the yield 74.7 MPa and ends at damage.sph.eps_pl_D = 0.32 as required;
#  - all densities ±5 % (fibre 1780, matrix 1200, EHM 1548 kg/m³);
#  - contact penalty (contact.penalty_factor 0.1) and cohesive stiffness
#    (materials.interface.penalty_kappa 50) × 1/2 and × 2; the cohesive cases are a
#    control for SPH, which has no cohesive elements (expected ΔF = 0);
#  - layer offset (workpiece.layer_offset_um, along the fibre normal): 0 = the cutting plane
#    through a fibre centre (the base), 3.75 µm = through a fibre/matrix interface (D/2),
#    6.25 µm = through the middle of the matrix layer (half the 12.5 µm period).
version: 1
name: sensitivity-2d
description: "one-at-a-time sensitivity of Fc, Ft at θ = 0 and 90°, SPH and FEM"
base: ../configs/sph-2d-0deg.yaml
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 90]
    method.kind: [sph, fem]
  cases:
    - {label: base}
    - label: ultimate-minus20pc
      materials.matrix.hardening: [[0.0, 74.7], [0.04, 83.2373], [0.08, 88.4154], [0.12, 91.5561], [0.16, 93.461], [0.2, 94.6164], [0.24, 95.3172], [0.28, 95.7422], [0.32, 96.0]]
    - label: ultimate-plus20pc
      materials.matrix.hardening: [[0.0, 74.7], [0.04, 102.4762], [0.08, 119.3233], [0.12, 129.5415], [0.16, 135.7392], [0.2, 139.4983], [0.24, 141.7783], [0.28, 143.1612], [0.32, 144.0]]
    - label: density-minus5pc
      materials.fibre.density_kg_per_m3: 1691.0
      materials.matrix.density_kg_per_m3: 1140.0
      materials.ehm.density_kg_per_m3: 1470.6
    - label: density-plus5pc
      materials.fibre.density_kg_per_m3: 1869.0
      materials.matrix.density_kg_per_m3: 1260.0
      materials.ehm.density_kg_per_m3: 1625.4
    - {label: contact-penalty-x0.5, contact.penalty_factor: 0.05}
    - {label: contact-penalty-x2, contact.penalty_factor: 0.2}
    - {label: cohesive-stiffness-x0.5, materials.interface.penalty_kappa: 25.0}
    - {label: cohesive-stiffness-x2, materials.interface.penalty_kappa: 100.0}
    - {label: offset-interface, workpiece.layer_offset_um: 3.75}
    - {label: offset-matrix, workpiece.layer_offset_um: 6.25}
