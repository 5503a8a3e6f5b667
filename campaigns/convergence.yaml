# Convergence of the 2D results, at θ = 0° and 90°:
#  - resolution sweep at the default effective speed (25 m/s): SPH spacing and FEM seed
#    2, 1.5, 1, 0.75, 0.5 µm (2 µm is the coarsest with two spacings across the 5 µm
#    matrix layer at 60 %);
#  - scaled-speed sweep at 1 µm: time_scaling.speed_factor 750, 1500, 6000 (6.25, 12.5,
#    50 m/s; the 3000 = 25 m/s point is the 1 µm case of the resolution sweep; 6000 keeps
#    the inertial stress at 6 % of the matrix yield, below the 10 % limit).
# Labels: <method>-res<size> and <method>-speed<factor>; the report measures each case's error
# against the finest case of its sweep.
version: 1
name: convergence-2d
description: "2D resolution and scaled-speed sweeps, SPH and FEM, θ = 0 and 90°"
base:
  version: 1
  dimension: 2
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 90]
  cases:
    - {label: sph-res2,    method: {kind: sph, spacing_um: 2.0}}
    - {label: sph-res1.5,  method: {kind: sph, spacing_um: 1.5}}
    - {label: sph-res1,    method: {kind: sph, spacing_um: 1.0}}
    - {label: sph-res0.75, method: {kind: sph, spacing_um: 0.75}}
    - {label: sph-res0.5,  method: {kind: sph, spacing_um: 0.5}}
    - {label: fem-res2,    method: {kind: fem, seed_um: 2.0}}
    - {label: fem-res1.5,  method: {kind: fem, seed_um: 1.5}}
    - {label: fem-res1,    method: {kind: fem, seed_um: 1.0}}
    - {label: fem-res0.75, method: {kind: fem, seed_um: 0.75}}
    - {label: fem-res0.5,  method: {kind: fem, seed_um: 0.5}}
    - {label: sph-speed750,  method: {kind: sph, spacing_um: 1.0}, time_scaling.speed_factor: 750}
    - {label: sph-speed1500, method: {kind: sph, spacing_um: 1.0}, time_scaling.speed_factor: 1500}
    - {label: sph-speed6000, method: {kind: sph, spacing_um: 1.0}, time_scaling.speed_factor: 6000}
    - {label: fem-speed750,  method: {kind: fem, seed_um: 1.0}, time_scaling.speed_factor: 750}
    - {label: fem-speed1500, method: {kind: fem, seed_um: 1.0}, time_scaling.speed_factor: 1500}
    - {label: fem-speed6000, method: {kind: fem, seed_um: 1.0}, time_scaling.speed_factor: 6000}
