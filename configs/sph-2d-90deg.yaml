# The paper's case: SPH micro zone (particles), tied to an FE EHM zone, 2D plane strain, fibre orientation θ = 90°.
# Machining (Table 2) and materials (Table 1) at their defaults; the cut length is derived from θ
# (DESIGN "Cut length"). Full list: cfrpcut validate --dump.
version: 1
name: sph-2d-90deg
dimension: 2
workpiece:
  fibre_orientation_deg: 90
  # 60 µm below the cutting plane, not the rule's 30 (DESIGN "Micro zone": at least that): at 30 µm
  # the interfaces debond to the zone's bottom and the fibres snap at the tie (docs/fem.md "Micro-zone depth")
  micro_zone_depth_um: 60
method:
  kind: sph
  spacing_um: 1.0
