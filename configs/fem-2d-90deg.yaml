# The paper's case: FEM micro zone (fibre/matrix elements, cohesive interfaces), FE EHM zone, 2D plane strain, fibre orientation θ = 90°.
# Machining (Table 2) and materials (Table 1) at their defaults; the cut length and the micro-zone
# depth are derived from θ (DESIGN "Cut length", "Micro zone"). Full list: cfrpcut validate --dump.
version: 1
name: fem-2d-90deg
dimension: 2
workpiece:
  fibre_orientation_deg: 90
method:
  kind: fem
  seed_um: 1.0
