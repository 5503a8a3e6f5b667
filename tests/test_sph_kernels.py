"""SPH kernels and the corrected kernel gradient: closed forms and consistency."""

import numpy as np
import pytest
from sph_support import lattice

from cfrpcut.sph.gradient import (LAMBDA_FLOOR, correction_matrices, corrected_gradient,
                                  kernel_sums, regularised_inverse)
from cfrpcut.sph.kernels import CUBIC_SPLINE, WENDLAND_C2, kernel_f_many, kernel_w_many
from cfrpcut.sph.neighbours import build_verlet

DX = 1e-6
KINDS = [WENDLAND_C2, CUBIC_SPLINE]


@pytest.mark.parametrize("kind", KINDS)
def test_kernel_integrates_to_one_and_gradient_is_derivative(kind):
    h = 1.3 * DX
    # ∫ W 2πr dr over [0, 2h] by the composite Simpson rule on 20 001 points: the integrand is
    # a piecewise polynomial (C² for Wendland, C² for the spline), Simpson error ~1e-16
    r = np.linspace(0.0, 2 * h, 20001)
    w = np.empty_like(r)
    kernel_w_many(kind, r, h, w)
    f = 2 * np.pi * r * w
    integral = (r[1] - r[0]) / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())
    assert abs(integral - 1.0) < 1e-10
    # F = (1/r) dW/dr against a central difference (step 1e-6 h: truncation ~1e-12 relative,
    # round-off ~1e-10 relative, up to 4e-10 at q = 1.95 where dW/dr → 0; 1e-8 leaves a
    # margin of 25), away from the cubic spline's knot at q = 1
    rr = np.array([0.3, 0.77, 1.2, 1.7, 1.95]) * h
    eps = 1e-6 * h
    wp = np.empty_like(rr)
    wm = np.empty_like(rr)
    fk = np.empty_like(rr)
    kernel_w_many(kind, rr + eps, h, wp)
    kernel_w_many(kind, rr - eps, h, wm)
    kernel_f_many(kind, rr, h, fk)
    num = (wp - wm) / (2 * eps) / rr
    assert np.allclose(fk, num, rtol=1e-8, atol=0.0)
    # compact support
    out = np.empty(2)
    kernel_w_many(kind, np.array([2 * h, 2.5 * h]), h, out)
    assert np.all(out == 0.0)


def _lattice_sums(kind, h_over_dx, n=21):
    x = lattice(n, n, DX)
    vol = np.full(len(x), DX * DX)
    h = h_over_dx * DX
    st, nb = build_verlet(x, 2 * h)
    sw = np.zeros(len(x))
    sg = np.zeros((len(x), 2))
    kernel_sums(x, vol, st, nb, h, kind, True, sw, sg)
    return x, vol, h, st, nb, sw, sg


def test_lattice_partition_of_unity_interior():
    c = 10 * 21 + 10  # centre particle: full support
    errs = []
    for hf in (1.2, 1.3, 1.5):
        x, vol, h, st, nb, sw, sg = _lattice_sums(WENDLAND_C2, hf)
        errs.append(abs(sw[c] - 1.0))
        # Σ V_j ∇W_ij = 0 exactly by the lattice symmetry; what is left is round-off of ~20
        # terms of size |∇W| V ~ 1/h: 1e-13/h is 1e3 × machine epsilon
        assert np.abs(sg[c]).max() * h < 1e-13
    # Σ V_j W_ij differs from ∫W = 1 by the lattice (aliasing) error of the kernel, which falls
    # with h/Δx: measured 1.8 %, 1.05 %, 0.51 % at 1.2, 1.3, 1.5 spacings; 2 % at h = 1.3 is the
    # bound the shipped smoothing length must meet, and the fall with h/Δx is what a wrong
    # normalisation (a constant offset) could not show
    assert errs[1] < 0.02
    assert errs[0] > errs[1] > errs[2]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("perturb", [0.0, 0.1])
def test_corrected_gradient_reproduces_linear_field_everywhere(kind, perturb):
    rng = np.random.default_rng(1)
    n = 16
    x = lattice(n, n, DX) + perturb * DX * rng.uniform(-1, 1, (n * n, 2))
    vol = np.full(len(x), DX * DX)
    h = 1.3 * DX
    st, nb = build_verlet(x, 2 * h)
    lc = np.zeros((len(x), 2, 2))
    lam = np.zeros(len(x))
    correction_matrices(x, vol, st, nb, h, kind, LAMBDA_FLOOR, lc, lam)
    # every particle, corners included, is corrected exactly at the default floor
    assert lam.min() > LAMBDA_FLOOR
    g = np.array([3.0e5, -1.7e5])  # a linear field f = g·x + 7
    f = x @ g + 7.0
    out = np.zeros((len(x), 2))
    corrected_gradient(x, f, vol, lc, st, nb, h, kind, out)
    # exact up to round-off: the sums cancel terms of size |g| · 2h, relative error ~1e-13
    assert np.abs(out - g).max() < 1e-10 * np.abs(g).max()
    # the uncorrected gradient is wrong at the free surface (the test can fail)
    eye = np.zeros_like(lc)
    eye[:, 0, 0] = eye[:, 1, 1] = 1.0
    corrected_gradient(x, f, vol, eye, st, nb, h, kind, out)
    assert np.abs(out - g).max() > 0.3 * np.abs(g).max()


def test_regularised_inverse():
    # well conditioned: the exact inverse
    b = np.array([[0.9, 0.1], [0.1, 0.5]])
    lxx, lxy, lyy = regularised_inverse(b[0, 0], b[0, 1], b[1, 1], 0.1)
    assert np.allclose([[lxx, lxy], [lxy, lyy]] @ b, np.eye(2), atol=1e-14)
    # rank one (collinear neighbours): finite, λ → λ/(λ² + μ) with μ = floor² (λ_min = 0)
    e = np.array([np.cos(0.3), np.sin(0.3)])
    b = 0.8 * np.outer(e, e)
    lxx, lxy, lyy = regularised_inverse(b[0, 0], b[0, 1], b[1, 1], 0.1)
    L = np.array([[lxx, lxy], [lxy, lyy]])
    assert np.allclose(L, 0.8 / (0.64 + 0.01) * np.outer(e, e), atol=1e-12)
    # continuity at the threshold: λ_min just above and below the floor agree to O(δ)
    lo = regularised_inverse(1.0, 0.0, 0.1 - 1e-9, 0.1)
    hi = regularised_inverse(1.0, 0.0, 0.1 + 1e-9, 0.1)
    assert abs(lo[2] - hi[2]) < 1e-6 * hi[2]
