"""Orthotropic elasticity in the material frame, with the SPH stiffness degradation of the paper.

The stiffness is always obtained by **inverting the compliance** (issue 3 item 1): Eq. 2 of
the paper, as printed, has ν12ν32/ν21ν23 where the inverse has ν12ν23/ν21ν32 (data.md,
"Known slips") and uses tensor shear strains (C44 = 2G12). Here shear strains are
engineering, so C44 = G12, C55 = G23, C66 = G13 (Voigt order 11, 22, 33, 12, 23, 13).

Engineering constants: ν_ij = −ε_j/ε_i under uniaxial σ_i, so the compliance has
S_ij = −ν_ij/E_i and symmetry of S is the reciprocity ν_ij/E_i = ν_ji/E_j (Eq. 3).

Damage (paper, Eq. 2 lines 4–7): E_i = E_i^DS (1 − d_i), ν_ij = ν_ij^DS (1 − d_i),
G_ij = G_ij^DS (1 − ds_ij) with ds_ij = 1 − (1 − d_i)(1 − d_j). Then ν_ij/E_i is unchanged
by damage, so Eq. 3 holds for the damaged material too (checked in the tests from the
inverse of C(d), not from this construction).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def damaged_constants(E1, E2, E3, nu12, nu13, nu23, G12, G13, G23, d1, d2, d3):
    """Degraded engineering constants of the paper (Eq. 2 lower block, Eq. 3).

    Returns (E1, E2, E3, ν12, ν13, ν23, G12, G13, G23) of the damaged material. The minor
    ratios follow from reciprocity (Eq. 3): ν21 = ν12 E2/E1 = ν21^DS (1 − d2), etc.
    """
    ds12 = 1.0 - (1.0 - d1) * (1.0 - d2)
    ds13 = 1.0 - (1.0 - d1) * (1.0 - d3)
    ds23 = 1.0 - (1.0 - d2) * (1.0 - d3)
    return (E1 * (1.0 - d1), E2 * (1.0 - d2), E3 * (1.0 - d3),
            nu12 * (1.0 - d1), nu13 * (1.0 - d1), nu23 * (1.0 - d2),
            G12 * (1.0 - ds12), G13 * (1.0 - ds13), G23 * (1.0 - ds23))


@njit(cache=True)
def compliance(E1, E2, E3, nu12, nu13, nu23, G12, G13, G23):
    """6x6 orthotropic compliance S (strain = S·stress, engineering shear), material frame."""
    S = np.zeros((6, 6))
    S[0, 0] = 1.0 / E1
    S[1, 1] = 1.0 / E2
    S[2, 2] = 1.0 / E3
    S[0, 1] = S[1, 0] = -nu12 / E1
    S[0, 2] = S[2, 0] = -nu13 / E1
    S[1, 2] = S[2, 1] = -nu23 / E2
    S[3, 3] = 1.0 / G12
    S[4, 4] = 1.0 / G23
    S[5, 5] = 1.0 / G13
    return S


@njit(cache=True)
def stiffness_from_compliance(S):
    """Invert an orthotropic compliance: 3x3 normal block by cofactors, shear diagonal.

    Raises if the normal block is not positive definite (inadmissible constants).
    """
    a, b, c = S[0, 0], S[0, 1], S[0, 2]
    e, f = S[1, 1], S[1, 2]
    i = S[2, 2]
    m0 = a
    m1 = a * e - b * b
    det = a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c)
    if not (m0 > 0.0 and m1 > 0.0 and det > 0.0):
        raise ValueError("orthotropic compliance is not positive definite: check the Poisson ratios")
    C = np.zeros((6, 6))
    C[0, 0] = (e * i - f * f) / det
    C[1, 1] = (a * i - c * c) / det
    C[2, 2] = (a * e - b * b) / det
    C[0, 1] = C[1, 0] = (c * f - b * i) / det
    C[0, 2] = C[2, 0] = (b * f - c * e) / det
    C[1, 2] = C[2, 1] = (b * c - a * f) / det
    for k in range(3, 6):
        if not S[k, k] > 0.0:
            raise ValueError("orthotropic compliance: shear modulus must be positive")
        C[k, k] = 1.0 / S[k, k]
    return C


@njit(cache=True)
def orthotropic_stiffness(E1, E2, E3, nu12, nu13, nu23, G12, G13, G23, d1, d2, d3):
    """Material-frame stiffness C(d) (6,6): damaged constants, compliance, inverse."""
    k = damaged_constants(E1, E2, E3, nu12, nu13, nu23, G12, G13, G23, d1, d2, d3)
    return stiffness_from_compliance(compliance(k[0], k[1], k[2], k[3], k[4], k[5],
                                                k[6], k[7], k[8]))


def engineering_constants(C: np.ndarray) -> dict:
    """Engineering constants read back from a material-frame stiffness (Python helper).

    Returns E1..E3, all six ν_ij = −ε_j/ε_i under σ_i alone (= −S_ji/S_ii) and G12, G23, G13.
    """
    S = np.linalg.inv(C)
    out = {f"E{i + 1}": 1.0 / S[i, i] for i in range(3)}
    for i in range(3):
        for j in range(3):
            if i != j:
                out[f"nu{i + 1}{j + 1}"] = -S[j, i] / S[i, i]
    out["G12"], out["G23"], out["G13"] = 1.0 / S[3, 3], 1.0 / S[4, 4], 1.0 / S[5, 5]
    return out
