"""The finite-time release of a failed material point (`damage.sph.release_steps`,
`damage.fem.release_steps`; an experiment, off by default): its release factor r falls from
1 to 0 in n equal steps, and each method scales what the failure removes by r. The crack
band (`damage.fem.crack_band_um`, also off by default) lets r fall with the plastic strain
instead: `softening_factor`; the fibre band (`damage.fem.fibre_band_um`) with the fibre's
failure index: `fibre_softening_factor`."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def release_step(r, n):
    """r after one more of n steps: r − 1/n, and exactly 0 at the n-th step whatever the
    rounding of n subtractions."""
    r_new = r - 1.0 / n
    return 0.0 if r_new < 0.5 / n else r_new


@njit(cache=True, inline="always")
def softening_factor(r, eps_pl, eps_u, eps_f):
    """Linear softening past the ultimate point: r = 1 − (ε̄pl − ε̄u)/(ε̄f − ε̄u), clipped to
    [0, r] (it never recovers), exactly 0 from ε̄f on."""
    if eps_pl >= eps_f:
        return 0.0
    s = 1.0 - (eps_pl - eps_u) / (eps_f - eps_u)
    return min(r, max(0.0, s))


@njit(cache=True, inline="always")
def fibre_softening_factor(r, phi, k):
    """Linear softening of a brittle point past its strength, with the failure index
    φ = max(σ1/Xt, −σ3/Xc) of the intact stress (1 at the criterion): the scaled stress
    r·φ·σ* falls linearly from σ* at φ = 1 to 0 at φ = k (k > 1), so r = (k − φ)/((k − 1)·φ),
    clipped to [0, r] (it never recovers), exactly 0 from φ = k on. Along a proportional
    path the point then does k × the work it holds at the criterion (½σ*:ε*), where deleting
    it there would dissipate 1 ×."""
    if phi >= k:
        return 0.0
    s = (k - phi) / ((k - 1.0) * phi)
    return min(r, max(0.0, s))
