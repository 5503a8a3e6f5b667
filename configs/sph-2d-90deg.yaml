# The paper's case: SPH micro zone (particles), tied to an FE EHM zone, 2D plane strain, fibre orientation θ = 90°.
# Machining (Table 2) and materials (Table 1) at their defaults; the cut length and the micro-zone
# depth are derived from θ (DESIGN "Cut length", "Micro zone"). Full list: cfrpcut validate --dump.
version: 1
name: sph-2d-90deg
dimension: 2
workpiece:
  fibre_orientation_deg: 90
method:
  kind: sph
  spacing_um: 1.0
