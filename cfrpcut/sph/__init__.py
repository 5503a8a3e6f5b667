"""SPH for solids in 2D plane strain (updated Lagrangian): the method's passes (docs/sph.md).

Modules, one concept each:
  kernels     Wendland C2 / cubic spline W and F = (1/r) dW/dr
  neighbours  cell lists (counting sort), Verlet lists with a skin (`VerletList`,
              `build_verlet`, `verlet_maintain`, `cell_sort`)
  gradient    regularised corrected kernel gradient, the kinematics pass (L_i, ∇v_i)
  equations   right-hand side (stress divergence, artificial viscosity, artificial stress, power
              terms), deformation gradient + continuity density update
  timestep    the SPH stable step
  ghosts      mirror / periodic image particles
"""
