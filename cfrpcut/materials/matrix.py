"""Epoxy matrix: isotropic elasticity, J2 plasticity with tabulated isotropic hardening, Eq. 1.

* Radial return, exact for the piecewise-linear table: the consistency equation
  q_trial − 3GΔλ = σ_y(ε̄pl + Δλ) is linear on each segment and is solved segment by
  segment (flat beyond the last point), so σ_vm = σ_y(ε̄pl) after every plastic step.
* Damage initiation (Eq. 1): ω_D = ∫ dε̄pl / ε̄pl_D, ε̄pl_D = 0.32 (data.md).
  SPH mode: when ω_D ≥ 1 the point is ``damaged`` for ever and the returned stress is
  σ = (1 − D)·σ̄, σ̄ the effective stress of the intact law (which keeps evolving, so at
  ε̄pl = 1 σ̄ = σ_ult and σ = 0.2 σ_ult with D = 0.8). The jump releases the elastic energy
  D·W̄e with W̄e = ½ σ̄:S:σ̄, returned for the energy balance.
  FEM mode: ``failed`` is set when the von Mises stress reaches the ultimate stress (the
  last table value); since σ_vm = σ_y(ε̄pl) in plastic flow and the table reaches its
  ultimate exactly at ε̄pl_D, it fires at the same increment as ω_D = 1 (data.md).
* Energy per unit volume: plastic dissipation Δw_p = (1 − D_old)·σ_y(ε̄pl_new)·Δλ, the
  work σ_new:Δε_p of the backward-Euler return (≥ 0), D_old = D if damaged before the step.
* Large deformation: the stress lives in the unrotated frame (σ̂ = Rᵀσ̄R), the increment
  is the midpoint strain increment rotated into it (kinematics.unrotated_increment9); the
  Cauchy stress is σ = (1 − D)·R σ̂ Rᵀ. (The law is isotropic, so a Jaumann rate would also
  be objective; the unrotated frame is used for uniformity with the fibre.)

State per point: [ε̄pl, ω_D, damaged, failed]; stress state: σ̂ (6,), effective, unrotated.
"""

from __future__ import annotations

import math

from numba import njit

from .kinematics import unrotated_increment9
from .props import (MAT_D, MAT_DEGRADE, MAT_EPS_D, MAT_G, MAT_K, MAT_NTAB, MAT_SIG_ULT,
                    MAT_TAB)
from .voigt import load9, rot6


@njit(cache=True, inline="always")
def flow_stress(eps_pl, props):
    """σ_y(ε̄pl) of the piecewise-linear table, flat beyond its last point (Pa)."""
    n = int(props[MAT_NTAB])
    e = MAT_TAB
    s = MAT_TAB + n
    if eps_pl >= props[e + n - 1]:
        return props[s + n - 1]
    k = 0
    while k < n - 2 and eps_pl >= props[e + k + 1]:
        k += 1
    h = (props[s + k + 1] - props[s + k]) / (props[e + k + 1] - props[e + k])
    return props[s + k] + h * (eps_pl - props[e + k])


@njit(cache=True, inline="always")
def _plastic_multiplier(q_trial, eps0, props):
    """Δλ solving q_trial − 3GΔλ = σ_y(eps0 + Δλ) exactly on the piecewise-linear table."""
    n = int(props[MAT_NTAB])
    e = MAT_TAB
    s = MAT_TAB + n
    G3 = 3.0 * props[MAT_G]
    k = 0
    while k < n - 1 and eps0 >= props[e + k + 1]:
        k += 1
    while True:
        if k >= n - 1:           # flat part
            return (q_trial - props[s + n - 1]) / G3
        h = (props[s + k + 1] - props[s + k]) / (props[e + k + 1] - props[e + k])
        dl = (q_trial - props[s + k] - h * (eps0 - props[e + k])) / (G3 + h)
        if eps0 + dl <= props[e + k + 1]:
            return dl
        k += 1


@njit(cache=True, inline="always")
def return_map_t(sbar, state, de, props):
    """Effective-stress update on the unrotated stress σ̄ (6,) in place.

    de: 6-tuple strain increment (engineering shear). Returns (Δw_p, Δw_damage) J/m³.
    """
    G = props[MAT_G]
    K = props[MAT_K]
    tr = de[0] + de[1] + de[2]
    lam = K - 2.0 * G / 3.0
    t0 = sbar[0] + lam * tr + 2.0 * G * de[0]
    t1 = sbar[1] + lam * tr + 2.0 * G * de[1]
    t2 = sbar[2] + lam * tr + 2.0 * G * de[2]
    t3 = sbar[3] + G * de[3]
    t4 = sbar[4] + G * de[4]
    t5 = sbar[5] + G * de[5]
    p = (t0 + t1 + t2) / 3.0
    s0 = t0 - p
    s1 = t1 - p
    s2 = t2 - p
    q = math.sqrt(1.5 * (s0 * s0 + s1 * s1 + s2 * s2 + 2.0 * (t3 * t3 + t4 * t4 + t5 * t5)))
    eps0 = state[0]
    dwp = 0.0
    if q > flow_stress(eps0, props):
        dl = _plastic_multiplier(q, eps0, props)
        eps1 = eps0 + dl
        sy = flow_stress(eps1, props)
        f = sy / q                       # = 1 − 3GΔλ/q, radial scaling of the deviator
        s0 *= f
        s1 *= f
        s2 *= f
        t3 *= f
        t4 *= f
        t5 *= f
        state[0] = eps1
        state[1] += dl / props[MAT_EPS_D]                       # Eq. 1
        dfac = (1.0 - props[MAT_D]) if state[2] > 0.5 else 1.0
        dwp = dfac * sy * dl
        if sy >= props[MAT_SIG_ULT]:
            state[3] = 1.0                                      # FEM: σ_vm = σ_ult
    sbar[0] = s0 + p
    sbar[1] = s1 + p
    sbar[2] = s2 + p
    sbar[3] = t3
    sbar[4] = t4
    sbar[5] = t5
    dwd = 0.0
    if props[MAT_DEGRADE] > 0.5 and state[2] < 0.5 and state[1] >= 1.0:
        state[2] = 1.0                                          # SPH: D at once, for ever
        we = 0.5 * p * p / K + 0.25 * (s0 * s0 + s1 * s1 + s2 * s2
                                       + 2.0 * (t3 * t3 + t4 * t4 + t5 * t5)) / G
        dwd = props[MAT_D] * we
    return dwp, dwd


@njit(cache=True, inline="always")
def matrix_stress_update(sbar, state, deps, props, sigma):
    """Small-strain entry: effective stress σ̄ (6,) in/out, state (4,) in/out, deps (6,)
    strain increment (engineering shear), sigma (6,) out = (1 − D)σ̄ if damaged else σ̄.
    Returns (Δw_p, Δw_damage) per unit volume (J/m³)."""
    dwp, dwd = return_map_t(sbar, state,
                            (deps[0], deps[1], deps[2], deps[3], deps[4], deps[5]), props)
    fac = (1.0 - props[MAT_D]) if state[2] > 0.5 else 1.0
    for k in range(6):
        sigma[k] = fac * sbar[k]
    return dwp, dwd


@njit(cache=True, inline="always")
def _matrix_update9(f_old, f_new, shat, state, props, sigma):
    ok, d, r = unrotated_increment9(f_old, f_new)
    if not ok:
        for k in range(6):
            sigma[k] = 0.0
        return False, 0.0, 0.0
    dwp, dwd = return_map_t(shat, state, (d[0], d[1], d[2], 2.0 * d[3], 2.0 * d[4], 2.0 * d[5]),
                            props)
    fac = (1.0 - props[MAT_D]) if state[2] > 0.5 else 1.0
    out = rot6(r, (shat[0], shat[1], shat[2], shat[3], shat[4], shat[5]), False)
    for k in range(6):
        sigma[k] = fac * out[k]
    return True, dwp, dwd


@njit(cache=True, inline="always")
def matrix_update(F_old, F_new, shat, state, props, sigma):
    """Per-point large-deformation update.

    F_old, F_new: (3,3) deformation gradients at the start/end of the step; shat: (6,)
    effective stress in the unrotated frame, in/out; state: (4,) in/out; sigma: (6,) out,
    Cauchy, global, Pa. Returns (ok, Δw_p, Δw_damage), energies in J/m³ (current volume);
    ok False when det F <= 0 (state untouched, sigma = 0).
    """
    return _matrix_update9(load9(F_old), load9(F_new), shat, state, props, sigma)


@njit(cache=True, inline="always")
def _rot_z(c, s, a):
    """Q a Qᵀ of a symmetric tensor a (6-tuple) for the rotation Q about z by (cos, sin) =
    (c, s); (c, −s) gives Qᵀ a Q. The plane-strain specialisation of voigt.rot6."""
    a00, a11, a22, a01, a12, a02 = a
    cc = c * c
    ss = s * s
    cs = c * s
    return (cc * a00 - 2.0 * cs * a01 + ss * a11,
            ss * a00 + 2.0 * cs * a01 + cc * a11,
            a22,
            cs * (a00 - a11) + (cc - ss) * a01,
            s * a02 + c * a12,
            c * a02 - s * a12)


@njit(cache=True, inline="always")
def _plane_rotation(f00, f01, f10, f11):
    """(cos, sin) of the rotation of a plane F = R U (F33 = 1 > 0), det F > 0: R is the in-plane
    rotation by atan2(F21 − F12, F11 + F22) (kinematics.polar9's closed form)."""
    a = f00 + f11
    b = f10 - f01
    n = math.sqrt(a * a + b * b)
    return a / n, b / n


@njit(cache=True, inline="always")
def matrix_update_plane(F2_old, F2_new, shat, state, props, sigma):
    """matrix_update for 2D plane strain from (2,2) in-plane F's (F33 = 1, ε33 = 0).

    The same update as the 3D path (kinematics.unrotated_increment9 + return_map_t + rot6),
    written for F33 = 1: the midpoint increment sym(ΔF F_mid⁻¹) has no zz / out-of-plane part,
    the polar rotations are about z in closed form, and the rotations act on the in-plane
    components only (equal to the 3D path to round-off, tests/test_materials_matrix.py)."""
    o00, o01, o10, o11 = F2_old[0, 0], F2_old[0, 1], F2_old[1, 0], F2_old[1, 1]
    n00, n01, n10, n11 = F2_new[0, 0], F2_new[0, 1], F2_new[1, 0], F2_new[1, 1]
    m00 = 0.5 * (o00 + n00)
    m01 = 0.5 * (o01 + n01)
    m10 = 0.5 * (o10 + n10)
    m11 = 0.5 * (o11 + n11)
    det_m = m00 * m11 - m01 * m10
    det_n = n00 * n11 - n01 * n10
    if not (det_m > 0.0 and det_n > 0.0):
        for k in range(6):
            sigma[k] = 0.0
        return False, 0.0, 0.0
    inv = 1.0 / det_m
    d00 = n00 - o00
    d01 = n01 - o01
    d10 = n10 - o10
    d11 = n11 - o11
    # L = ΔF F_mid⁻¹, F_mid⁻¹ = (m11, −m01; −m10, m00) / det
    l00 = (d00 * m11 - d01 * m10) * inv
    l01 = (d01 * m00 - d00 * m01) * inv
    l10 = (d10 * m11 - d11 * m10) * inv
    l11 = (d11 * m00 - d10 * m01) * inv
    cm, sm = _plane_rotation(m00, m01, m10, m11)
    # unrotated increment R_midᵀ D R_mid (tensor components), then engineering shear
    e = _rot_z(cm, -sm, (l00, l11, 0.0, 0.5 * (l01 + l10), 0.0, 0.0))
    dwp, dwd = return_map_t(shat, state, (e[0], e[1], e[2], 2.0 * e[3], 2.0 * e[4], 2.0 * e[5]),
                            props)
    fac = (1.0 - props[MAT_D]) if state[2] > 0.5 else 1.0
    cn, sn = _plane_rotation(n00, n01, n10, n11)
    out = _rot_z(cn, sn, (shat[0], shat[1], shat[2], shat[3], shat[4], shat[5]))
    for k in range(6):
        sigma[k] = fac * out[k]
    return True, dwp, dwd


@njit(cache=True, inline="always")
def matrix_elastic_energy(shat, state, props):
    """Stored elastic energy density (J/m³): (1 − D)·W̄e if damaged else W̄e, with
    W̄e = p²/(2K) + s:s/(4G) of the effective stress (e.g. eroded energy in FEM)."""
    K = props[MAT_K]
    G = props[MAT_G]
    p = (shat[0] + shat[1] + shat[2]) / 3.0
    s0 = shat[0] - p
    s1 = shat[1] - p
    s2 = shat[2] - p
    we = 0.5 * p * p / K + 0.25 * (s0 * s0 + s1 * s1 + s2 * s2
                                   + 2.0 * (shat[3] ** 2 + shat[4] ** 2 + shat[5] ** 2)) / G
    return (1.0 - props[MAT_D]) * we if state[2] > 0.5 else we
