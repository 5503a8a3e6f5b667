# Quickstart: a REDUCED scene for a first run in minutes, not the paper's case.
# SPH, 2D plane strain, θ = 0°, the paper's tool, depth of cut and materials, but
#   - particle spacing 2 µm instead of 1 µm (still two spacings across the 5 µm matrix layer),
#   - a 40 µm cut instead of the derived 113 µm (too short for steady forces and the bouncing back).
# The full case is configs/sph-2d-0deg.yaml.
version: 1
name: quickstart
dimension: 2
cut:
  length_um: 40.0
workpiece:
  fibre_orientation_deg: 0
method:
  kind: sph
  spacing_um: 2.0
output:
  n_frames: 10
