"""Equivalent homogeneous material (EHM): orthotropic elastic, axes along the fibre, total form.

Same kinematics and stress measure as the fibre (``fibre.py``): σ = R Q0 [C ε̂] Q0ᵀ Rᵀ with
ε̂ = Q0ᵀ (U − I) Q0, C from the inverse of the Table 1 EHM compliance (data.md: E2 and G12
are not the rule of mixtures; used as given). No damage: the EHM zone is kept away from
the tool (DESIGN.md), so ``ehm_props`` switches the criterion off.
"""

from __future__ import annotations

from numba import njit

from .fibre import _c_times, material_strain_t, ortho_stress_t
from .props import ORTHO_C0
from .voigt import load9, load9_plane, rot6

# EHM has no state of its own; the kernels take a dummy (2,) state so that the solvers can
# treat it as an orthotropic point (it stays zero because the criterion is off).
EHM_NSTATE = 2


@njit(cache=True, inline="always")
def ehm_update(F, state, props, sigma):
    """Per-point EHM update. F (3,3); state (2,) (stays 0); props ``ehm_props()``;
    sigma (6,) out, Cauchy global Pa. Returns ok (det F > 0)."""
    ok, eps, g = material_strain_t(load9(F), props)
    if not ok:
        for k in range(6):
            sigma[k] = 0.0
        return False
    s, _rel = ortho_stress_t(eps, state, props)
    out = rot6(g, s, False)
    for k in range(6):
        sigma[k] = out[k]
    return True


@njit(cache=True, inline="always")
def ehm_update_plane(F2, state, props, sigma):
    """ehm_update for 2D plane strain from the (2,2) in-plane F (F33 = 1). Returns ok."""
    ok, eps, g = material_strain_t(load9_plane(F2), props)
    if not ok:
        for k in range(6):
            sigma[k] = 0.0
        return False
    s, _rel = ortho_stress_t(eps, state, props)
    out = rot6(g, s, False)
    for k in range(6):
        sigma[k] = out[k]
    return True


@njit(cache=True, inline="always")
def ehm_stress_material(eps, props, sig):
    """Small-strain EHM law in the material frame: sig (6,) = C eps (engineering shear)."""
    s = _c_times(props, ORTHO_C0, eps[0], eps[1], eps[2], eps[3], eps[4], eps[5])
    for k in range(6):
        sig[k] = s[k]
