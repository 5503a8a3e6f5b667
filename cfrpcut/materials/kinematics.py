"""Kinematics for objective large-rotation updates: polar decomposition F = R·U.

The anisotropic laws (fibre, EHM) and the matrix all live in the *unrotated* frame
(Green–Naghdi / PRONTO style, as LAMMPS TLSPH): a tensor Â in that frame is carried to
the current configuration by A = R Â Rᵀ. The stiffness therefore turns with the material
and no Jaumann rate acts on an anisotropic law (issue 3 item 5).

F is the deformation gradient from the stress-free reference configuration (SPH integrates
it from the velocity gradient; FEM gets it from the nodes). 2D plane strain passes the
3x3 F with F13 = F23 = F31 = F32 = 0 and F33 = 1 (ε33 = 0) and takes an exact closed-form
path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .voigt import load9, matmul9, rot6

POLAR_TOL = 1e-9   # Newton stop on max |X_{k+1} - X_k| ≈ error of X_k: convergence is
#                    quadratic (e_{k+1} ≈ e_k²/2), so the returned X_{k+1} is accurate to
#                    ~1e-18, i.e. round-off (tests: |RU − F|, |RᵀR − I| < 1e-13)
POLAR_MAXIT = 40


@njit(cache=True, inline="always")
def _cof_det(x):
    x00, x01, x02, x10, x11, x12, x20, x21, x22 = x
    c00 = x11 * x22 - x12 * x21
    c01 = x12 * x20 - x10 * x22
    c02 = x10 * x21 - x11 * x20
    c10 = x02 * x21 - x01 * x22
    c11 = x00 * x22 - x02 * x20
    c12 = x01 * x20 - x00 * x21
    c20 = x01 * x12 - x02 * x11
    c21 = x02 * x10 - x00 * x12
    c22 = x00 * x11 - x01 * x10
    det = x00 * c00 + x01 * c01 + x02 * c02
    return (c00, c01, c02, c10, c11, c12, c20, c21, c22), det


@njit(cache=True, inline="always")
def polar9(f):
    """Rotation of F = R·U, F a row-major 9-tuple. Returns (ok, R 9-tuple, U 6-tuple).

    ok is False when det F <= 0 (inverted point; R, U are then meaningless).
    Plane F (no out-of-plane coupling, F33 > 0): R is the in-plane rotation by
    atan2(F21 - F12, F11 + F22), exact since U11 + U22 > 0. Otherwise Higham's
    norm-scaled Newton iteration X <- (γX + X⁻ᵀ/γ)/2, quadratically convergent.
    """
    f00, f01, f02, f10, f11, f12, f20, f21, f22 = f
    cof, det = _cof_det(f)
    if not det > 0.0:
        return False, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if f02 == 0.0 and f12 == 0.0 and f20 == 0.0 and f21 == 0.0 and f22 > 0.0:
        a = f00 + f11
        b = f10 - f01
        n = math.sqrt(a * a + b * b)          # a = U11 + U22 > 0 is O(1)
        c = a / n
        s = b / n
        r = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    else:
        x = f
        for _ in range(POLAR_MAXIT):
            cof, det = _cof_det(x)
            # Higham's Frobenius-norm scaling γ = (‖X⁻¹‖/‖X‖)^½ (X⁻ᵀ = cof/det), no pow
            nx = 0.0
            nc = 0.0
            for k in range(9):
                nx += x[k] * x[k]
                nc += cof[k] * cof[k]
            g = math.sqrt(math.sqrt(nc / (det * det * nx)))
            ig = 1.0 / (g * det)
            xn = (0.5 * (g * x[0] + ig * cof[0]), 0.5 * (g * x[1] + ig * cof[1]),
                  0.5 * (g * x[2] + ig * cof[2]), 0.5 * (g * x[3] + ig * cof[3]),
                  0.5 * (g * x[4] + ig * cof[4]), 0.5 * (g * x[5] + ig * cof[5]),
                  0.5 * (g * x[6] + ig * cof[6]), 0.5 * (g * x[7] + ig * cof[7]),
                  0.5 * (g * x[8] + ig * cof[8]))
            err = 0.0
            for k in range(9):
                err = max(err, abs(xn[k] - x[k]))
            x = xn
            if err < POLAR_TOL:
                break
        r = x
    # U = Rᵀ F, symmetrised
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    u00 = r00 * f00 + r10 * f10 + r20 * f20
    u11 = r01 * f01 + r11 * f11 + r21 * f21
    u22 = r02 * f02 + r12 * f12 + r22 * f22
    u01 = 0.5 * ((r00 * f01 + r10 * f11 + r20 * f21) + (r01 * f00 + r11 * f10 + r21 * f20))
    u12 = 0.5 * ((r01 * f02 + r11 * f12 + r21 * f22) + (r02 * f01 + r12 * f11 + r22 * f21))
    u02 = 0.5 * ((r00 * f02 + r10 * f12 + r20 * f22) + (r02 * f00 + r12 * f10 + r22 * f20))
    return True, r, (u00, u11, u22, u01, u12, u02)


@njit(cache=True)
def polar_decomposition(F, R, U):
    """Array form: F (3,3) -> R (3,3), U (3,3), written in place. Returns ok (det F > 0)."""
    ok, r, u = polar9(load9(F))
    for i in range(3):
        for j in range(3):
            R[i, j] = r[3 * i + j]
    U[0, 0] = u[0]
    U[1, 1] = u[1]
    U[2, 2] = u[2]
    U[0, 1] = U[1, 0] = u[3]
    U[1, 2] = U[2, 1] = u[4]
    U[0, 2] = U[2, 0] = u[5]
    return ok


@njit(cache=True, inline="always")
def unrotated_increment9(f_old, f_new):
    """Midpoint strain increment in the unrotated frame (Hughes–Winget / PRONTO).

    Δε = sym(ΔF · F_mid⁻¹) with F_mid = (F_old + F_new)/2 is rotated by R_mid (polar of
    F_mid) into the unrotated frame: Δε̂ = R_midᵀ Δε R_mid. For a pure rotation the
    increment is exactly zero (Cayley transform), so no spurious stress is created.
    Returns (ok, Δε̂ 6-tuple of *tensor* components, R_new 9-tuple).
    """
    fm = (0.5 * (f_old[0] + f_new[0]), 0.5 * (f_old[1] + f_new[1]), 0.5 * (f_old[2] + f_new[2]),
          0.5 * (f_old[3] + f_new[3]), 0.5 * (f_old[4] + f_new[4]), 0.5 * (f_old[5] + f_new[5]),
          0.5 * (f_old[6] + f_new[6]), 0.5 * (f_old[7] + f_new[7]), 0.5 * (f_old[8] + f_new[8]))
    df = (f_new[0] - f_old[0], f_new[1] - f_old[1], f_new[2] - f_old[2],
          f_new[3] - f_old[3], f_new[4] - f_old[4], f_new[5] - f_old[5],
          f_new[6] - f_old[6], f_new[7] - f_old[7], f_new[8] - f_old[8])
    cof, det = _cof_det(fm)
    ok_m, r_mid, _u = polar9(fm)
    ok_n, r_new, _u2 = polar9(f_new)
    if not (ok_m and ok_n):
        return False, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), r_new
    inv = 1.0 / det
    # F_mid^{-1} = cofᵀ / det
    fmi = (cof[0] * inv, cof[3] * inv, cof[6] * inv,
           cof[1] * inv, cof[4] * inv, cof[7] * inv,
           cof[2] * inv, cof[5] * inv, cof[8] * inv)
    l = matmul9(df, fmi)
    d = (l[0], l[4], l[8], 0.5 * (l[1] + l[3]), 0.5 * (l[5] + l[7]), 0.5 * (l[2] + l[6]))
    return True, rot6(r_mid, d, True), r_new


def rotation_z(angle_rad: float) -> np.ndarray:
    """Rotation about z by angle_rad (counter-clockwise), (3,3). Python helper."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True)
def plane_strain_F(F2, F3):
    """2D plane strain: (2,2) in-plane deformation gradient -> (3,3) with F33 = 1 (ε33 = 0)."""
    for i in range(3):
        for j in range(3):
            F3[i, j] = 0.0
    F3[0, 0] = F2[0, 0]
    F3[0, 1] = F2[0, 1]
    F3[1, 0] = F2[1, 0]
    F3[1, 1] = F2[1, 1]
    F3[2, 2] = 1.0
