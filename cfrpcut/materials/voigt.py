"""Voigt conventions and small 3x3 tensor algebra shared by every material kernel.

One convention for the whole package (docs/materials.md):

* Voigt order ``[11, 22, 33, 12, 23, 13]`` — the order of the paper's Eq. 2
  (σ11, σ22, σ33, τ12, τ23, τ13).
* Stress vectors hold tensor components: ``s[3] = σ12``.
* Strain vectors hold **engineering** shear strains: ``e[3] = γ12 = 2 ε12``. With this
  choice σ = C e with C44 = G12 (not 2 G12 as in the VUMAT form of Eq. 2, data.md slip).
* Frames: a material frame is a rotation ``Q`` whose *columns* are the material axes
  (a1 along the fibre, a2, a3) written in global coordinates. A global tensor A has
  material components ``Âᵢⱼ = (Qᵀ A Q)ᵢⱼ``; back to global ``A = Q Â Qᵀ``.

Everything is allocation-free scalar code so that the per-point kernels stay fast
(no SciPy/LAPACK in nopython mode). SI units; angles in radians.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Voigt index -> (i, j)
VOIGT_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))


@njit(cache=True)
def stress_to_tensor(s, A):
    """Voigt stress (6,) -> symmetric tensor A (3,3), written in place."""
    A[0, 0] = s[0]
    A[1, 1] = s[1]
    A[2, 2] = s[2]
    A[0, 1] = s[3]
    A[1, 0] = s[3]
    A[1, 2] = s[4]
    A[2, 1] = s[4]
    A[0, 2] = s[5]
    A[2, 0] = s[5]


@njit(cache=True)
def tensor_to_stress(A, s):
    """Symmetric tensor (3,3) -> Voigt stress (6,) (symmetrised), in place."""
    s[0] = A[0, 0]
    s[1] = A[1, 1]
    s[2] = A[2, 2]
    s[3] = 0.5 * (A[0, 1] + A[1, 0])
    s[4] = 0.5 * (A[1, 2] + A[2, 1])
    s[5] = 0.5 * (A[0, 2] + A[2, 0])


@njit(cache=True)
def strain_to_tensor(e, A):
    """Voigt strain (6,), engineering shear -> tensor strain A (3,3), in place."""
    A[0, 0] = e[0]
    A[1, 1] = e[1]
    A[2, 2] = e[2]
    A[0, 1] = 0.5 * e[3]
    A[1, 0] = 0.5 * e[3]
    A[1, 2] = 0.5 * e[4]
    A[2, 1] = 0.5 * e[4]
    A[0, 2] = 0.5 * e[5]
    A[2, 0] = 0.5 * e[5]


@njit(cache=True)
def tensor_to_strain(A, e):
    """Tensor strain (3,3) -> Voigt strain (6,) with engineering shear, in place."""
    e[0] = A[0, 0]
    e[1] = A[1, 1]
    e[2] = A[2, 2]
    e[3] = A[0, 1] + A[1, 0]
    e[4] = A[1, 2] + A[2, 1]
    e[5] = A[0, 2] + A[2, 0]


@njit(cache=True)
def rotate_voigt(Q, s, out, strain, inverse):
    """Rotate a Voigt vector: out = Q S Qᵀ (inverse=False) or Qᵀ S Q (inverse=True).

    ``strain`` selects the engineering-shear convention of strain vectors. ``out`` may
    not alias ``s``. Allocation-free: the product is expanded on scalars.
    """
    f = 0.5 if strain else 1.0
    a00 = s[0]
    a11 = s[1]
    a22 = s[2]
    a01 = f * s[3]
    a12 = f * s[4]
    a02 = f * s[5]
    # rows of the tensor
    A = ((a00, a01, a02), (a01, a11, a12), (a02, a12, a22))
    for k in range(6):
        i, j = VOIGT_PAIRS[k]
        acc = 0.0
        for p in range(3):
            qpi = Q[p, i] if inverse else Q[i, p]
            row = A[p]
            t = 0.0
            for q in range(3):
                t += row[q] * (Q[q, j] if inverse else Q[j, q])
            acc += qpi * t
        out[k] = acc if k < 3 else acc / f


@njit(cache=True)
def von_mises(s):
    """Von Mises equivalent stress of a Voigt stress (Pa)."""
    d0 = s[0] - s[1]
    d1 = s[1] - s[2]
    d2 = s[2] - s[0]
    return math.sqrt(0.5 * (d0 * d0 + d1 * d1 + d2 * d2)
                     + 3.0 * (s[3] * s[3] + s[4] * s[4] + s[5] * s[5]))


@njit(cache=True, inline="always")
def principal_extremes(s):
    """(max, min) principal stress of a Voigt stress.

    Plane case (s[4] == s[5] == 0, every 2D plane-strain point): exact quadratic formula.
    Otherwise the trigonometric solution of the characteristic cubic (Smith 1961): the
    extreme eigenvalue that is simple is accurate to round-off; a repeated one carries an
    error of about 1e-8 of the deviatoric norm (acos near ±1), far below any strength.
    """
    if s[4] == 0.0 and s[5] == 0.0:
        c = 0.5 * (s[0] + s[1])
        h = 0.5 * (s[0] - s[1])
        r = math.sqrt(h * h + s[3] * s[3])      # no hypot: stresses are far from overflow
        a = c + r
        b = c - r
        mx = max(a, s[2])
        mn = min(b, s[2])
        return mx, mn
    q = (s[0] + s[1] + s[2]) / 3.0
    # deviator scaled by its largest entry: no under/overflow of p³ for any magnitude
    m = max(abs(s[0] - q), abs(s[1] - q), abs(s[2] - q), abs(s[3]), abs(s[4]), abs(s[5]))
    if m == 0.0:
        return q, q
    b00 = (s[0] - q) / m
    b11 = (s[1] - q) / m
    b22 = (s[2] - q) / m
    c01 = s[3] / m
    c12 = s[4] / m
    c02 = s[5] / m
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22
                   + 2.0 * (c01 * c01 + c12 * c12 + c02 * c02)) / 6.0)
    detb = (b00 * (b11 * b22 - c12 * c12)
            - c01 * (c01 * b22 - c12 * c02)
            + c02 * (c01 * c12 - b11 * c02))
    r = 0.5 * detb / (p * p * p)
    if r <= -1.0:
        phi = math.pi / 3.0
    elif r >= 1.0:
        phi = 0.0
    else:
        phi = math.acos(r) / 3.0
    e1 = q + 2.0 * m * p * math.cos(phi)
    e3 = q + 2.0 * m * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return e1, e3


def frame_from_angle(theta_rad: float) -> np.ndarray:
    """Material frame of a fibre at θ counter-clockwise from +x in the x-y plane.

    Columns: a1 = (cos θ, sin θ, 0) along the fibre, a2 = (−sin θ, cos θ, 0), a3 = z.
    """
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def stiffness_to_global(C: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """6x6 material-frame stiffness (stress = C·strain, engineering shear) -> global frame.

    Built from the 4th-order tensor (C_ijkl → Q_ip Q_jq Q_kr Q_ls C_pqrs) rather than a
    transcribed Bond matrix, so that it shares nothing with the kernels it checks.
    Python helper for tests and docs.
    """
    C4 = np.zeros((3, 3, 3, 3))
    for a, (i, j) in enumerate(VOIGT_PAIRS):
        for b, (k, l) in enumerate(VOIGT_PAIRS):
            for (p, q) in {(i, j), (j, i)}:
                for (r, t) in {(k, l), (l, k)}:
                    C4[p, q, r, t] = C[a, b]
    G4 = np.einsum("ip,jq,kr,ls,pqrs->ijkl", Q, Q, Q, Q, C4)
    out = np.empty((6, 6))
    for a, (i, j) in enumerate(VOIGT_PAIRS):
        for b, (k, l) in enumerate(VOIGT_PAIRS):
            out[a, b] = G4[i, j, k, l]
    return out


# --- tuple forms (registers, no allocation) used inside the per-point kernels -------------
# A 3x3 matrix is a 9-tuple in row-major order; a symmetric tensor is a 6-tuple of its
# *tensor* components in Voigt order (engineering factors are applied by the caller).

@njit(cache=True, inline="always")
def rot6(G, a, inverse):
    """Symmetric tensor a (6-tuple) -> G a Gᵀ (inverse=False) or Gᵀ a G (inverse=True)."""
    a00, a11, a22, a01, a12, a02 = a
    if inverse:
        g00, g10, g20, g01, g11, g21, g02, g12, g22 = G
    else:
        g00, g01, g02, g10, g11, g12, g20, g21, g22 = G
    # M = g a  (rows of g times a)
    m00 = g00 * a00 + g01 * a01 + g02 * a02
    m01 = g00 * a01 + g01 * a11 + g02 * a12
    m02 = g00 * a02 + g01 * a12 + g02 * a22
    m10 = g10 * a00 + g11 * a01 + g12 * a02
    m11 = g10 * a01 + g11 * a11 + g12 * a12
    m12 = g10 * a02 + g11 * a12 + g12 * a22
    m20 = g20 * a00 + g21 * a01 + g22 * a02
    m21 = g20 * a01 + g21 * a11 + g22 * a12
    m22 = g20 * a02 + g21 * a12 + g22 * a22
    # B = M gᵀ
    b00 = m00 * g00 + m01 * g01 + m02 * g02
    b11 = m10 * g10 + m11 * g11 + m12 * g12
    b22 = m20 * g20 + m21 * g21 + m22 * g22
    b01 = m00 * g10 + m01 * g11 + m02 * g12
    b12 = m10 * g20 + m11 * g21 + m12 * g22
    b02 = m00 * g20 + m01 * g21 + m02 * g22
    return (b00, b11, b22, b01, b12, b02)


@njit(cache=True, inline="always")
def matmul9(A, B):
    """Product of two 3x3 matrices given as row-major 9-tuples."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = A
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = B
    return (a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
            a00 * b02 + a01 * b12 + a02 * b22,
            a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21,
            a10 * b02 + a11 * b12 + a12 * b22,
            a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
            a20 * b02 + a21 * b12 + a22 * b22)


@njit(cache=True, inline="always")
def load9(A):
    """(3,3) array -> row-major 9-tuple."""
    return (A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2], A[2, 0], A[2, 1], A[2, 2])


@njit(cache=True, inline="always")
def load9_plane(F2):
    """(2,2) in-plane deformation gradient -> row-major 9-tuple with F33 = 1 (plane strain)."""
    return (F2[0, 0], F2[0, 1], 0.0, F2[1, 0], F2[1, 1], 0.0, 0.0, 0.0, 1.0)


@njit(cache=True, inline="always")
def store_stress6(a, s):
    """6-tuple of tensor components -> Voigt stress array (6,)."""
    for k in range(6):
        s[k] = a[k]
