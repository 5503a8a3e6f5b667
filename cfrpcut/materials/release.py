"""The finite-time release of a failed material point (`damage.sph.release_steps`,
`damage.fem.release_steps`; an experiment, off by default): its release factor r falls from
1 to 0 in n equal steps, and each method scales what the failure removes by r."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def release_step(r, n):
    """r after one more of n steps: r − 1/n, and exactly 0 at the n-th step whatever the
    rounding of n subtractions."""
    r_new = r - 1.0 / n
    return 0.0 if r_new < 0.5 / n else r_new
