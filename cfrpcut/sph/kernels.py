"""SPH smoothing kernels in 2D (plane strain), as Numba kernels.

Both kernels have compact support 2h (q = r/h < 2). SI inside: r, h in m, W in 1/m².

- Wendland C2 (default): W(q) = 7/(4π h²) (1 − q/2)⁴ (1 + 2q). Positive Fourier transform,
  so no pairing instability at large neighbour counts; inflection at q = 1/2.
- Cubic B-spline (M4), 2D normalisation 10/(7π h²), support 2h (Monaghan's form), kept for
  comparison with the surveyed codes (mfree_iwf, PySPH).

The gradient is returned as F(r) = (1/r) dW/dr, so that ∇_i W_ij = F(r_ij) (x_i − x_j):
no division by r at the call site and a finite value at r → 0.
"""

import math

from numba import njit

WENDLAND_C2 = 0
CUBIC_SPLINE = 1

#: kernel support radius in units of h (both kernels)
SUPPORT = 2.0

_WC2 = 7.0 / (4.0 * math.pi)
_CS = 10.0 / (7.0 * math.pi)


@njit(cache=True, inline="always")
def kernel_w(kind, r, h):
    """W(r, h) in 1/m² for the kernel `kind` (WENDLAND_C2 or CUBIC_SPLINE); 0 for r ≥ 2h."""
    q = r / h
    if q >= 2.0:
        return 0.0
    if kind == WENDLAND_C2:
        a = 1.0 - 0.5 * q
        a2 = a * a
        return _WC2 / (h * h) * a2 * a2 * (1.0 + 2.0 * q)
    # cubic spline
    if q < 1.0:
        return _CS / (h * h) * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    b = 2.0 - q
    return _CS / (h * h) * 0.25 * b * b * b


@njit(cache=True, inline="always")
def kernel_f(kind, r, h):
    """F(r, h) = (1/r) dW/dr in 1/m⁴, so that ∇_i W_ij = F (x_i − x_j); 0 for r ≥ 2h.

    Wendland C2: dW/dr = −35 q (1 − q/2)³ / (4π h³), hence F = −35 (1 − q/2)³ / (4π h⁴).
    Cubic spline: dW/dq = σ(−3q + 9/4 q²) for q < 1, −¾σ(2 − q)² for 1 ≤ q < 2.
    """
    q = r / h
    if q >= 2.0:
        return 0.0
    if kind == WENDLAND_C2:
        a = 1.0 - 0.5 * q
        return -5.0 * _WC2 / (h * h * h * h) * a * a * a
    if q < 1.0:
        return _CS / (h * h * h * h) * (-3.0 + 2.25 * q)
    b = 2.0 - q
    # r = q h; F = (dW/dq)/(h r) and r > 0 here (q ≥ 1)
    return -_CS / (h * h * h) * 0.75 * b * b / r


@njit(cache=True, inline="always")
def kernel_wf(kind, r, h):
    """(W, F) together, sharing the polynomial's factors (both 0 for r ≥ 2h)."""
    q = r / h
    if q >= 2.0:
        return 0.0, 0.0
    if kind == WENDLAND_C2:
        a = 1.0 - 0.5 * q
        a3 = a * a * a
        ih2 = 1.0 / (h * h)
        return _WC2 * ih2 * a3 * a * (1.0 + 2.0 * q), -5.0 * _WC2 * ih2 * ih2 * a3
    return kernel_w(kind, r, h), kernel_f(kind, r, h)


@njit(cache=True)
def kernel_w_many(kind, r, h, out):
    """Vectorised `kernel_w` over r (n,): writes out (n,)."""
    for k in range(r.shape[0]):
        out[k] = kernel_w(kind, r[k], h)


@njit(cache=True)
def kernel_f_many(kind, r, h, out):
    """Vectorised `kernel_f` over r (n,): writes out (n,)."""
    for k in range(r.shape[0]):
        out[k] = kernel_f(kind, r[k], h)
