"""The SPH stable time step (explicit, one force evaluation per step).

    dt = min_i  cfl · h / (c_i (1 + 1.2 α) + 1.2 β |v_i|  + |v_i|)      acoustic + viscosity
             ,  cfl_a · √(h / |a_i|)                                   force (large accelerations)

c_i is the particle's *stiffest* longitudinal wave speed (for the fibre √(C11/ρ)); the 1.2 α
and 1.2 β terms are Monaghan's allowance for the viscous pressure (Monaghan 1992), β acting on
|μ| ≤ |v_ij| (bounded by 2 |v|max). cfl = 0.5 by default: the measured limit of the velocity-
Verlet SPH step is cfl ≈ 1.1–1.3 (elastic plate at h = 1.3 spacing, Wendland C2, α = 0.1:
stable at 1.1, unstable at 1.3; docs/sph.md); 0.5 keeps a factor 2 for the tool contact, for
particles that approach and for stiffening under compression. The minimum is taken serially, so dt is
the same for any thread count.
"""

import math

from numba import njit

CFL = 0.5
CFL_ACCEL = 0.25


@njit(cache=True)
def stable_dt(h, c, v, acc, alpha, beta, cfl, cfl_a):
    """Stable step (s). h (m); c (n,) m/s; v, acc (n, 2) m/s and m/s² (acc may be all zero)."""
    dt = 1e300
    for i in range(c.shape[0]):
        vi = math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1])
        d = c[i] * (1.0 + 1.2 * alpha) + (1.0 + 1.2 * beta) * vi
        if d > 0.0:
            t = cfl * h / d
            if t < dt:
                dt = t
        a = math.sqrt(acc[i, 0] * acc[i, 0] + acc[i, 1] * acc[i, 1])
        if a > 0.0:
            t = cfl_a * math.sqrt(h / a)
            if t < dt:
                dt = t
    return dt


def longitudinal_modulus_isotropic(E: float, nu: float) -> float:
    """Plane-strain / uniaxial-strain modulus M = E(1 − ν)/((1 + ν)(1 − 2ν)) (Pa)."""
    return E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
