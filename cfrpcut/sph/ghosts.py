"""Ghost (image) particles for mirror planes and periodic boundaries, 2D.

A ghost g is an image of a real particle s = src[g] under x_g = T x_s + b with T = diag(tx, ty),
tx, ty = ±1: a translation (periodic, T = I) or a reflection in an axis-aligned plane (mirror,
roller boundary). Ghosts are appended after the n_real real particles; they take part in the
neighbour lists and sums but are not integrated: after each pass the engine refreshes them
from their sources with the functions below (vectors v_g = T v_s, tensors A_g = T A_s T,
scalars copied). This is what gives a symmetry plane full kernel support (DESIGN.md, Scenes).
"""

import numpy as np
from numba import njit


class Ghosts:
    """A set of images: src (k,) int64, t (k, 2) = (tx, ty), b (k, 2) offset (m)."""

    def __init__(self, src, t, b):
        self.src = np.ascontiguousarray(src, dtype=np.int64)
        self.t = np.ascontiguousarray(t, dtype=np.float64).reshape(-1, 2)
        self.b = np.ascontiguousarray(b, dtype=np.float64).reshape(-1, 2)

    def __len__(self) -> int:
        return self.src.shape[0]

    @staticmethod
    def mirror(x: np.ndarray, axis: int, plane: float, width: float) -> "Ghosts":
        """Images of the real particles within `width` (m) of the plane x[axis] = plane."""
        sel = np.nonzero(np.abs(x[:, axis] - plane) < width)[0]
        t = np.ones((sel.size, 2))
        t[:, axis] = -1.0
        b = np.zeros((sel.size, 2))
        b[:, axis] = 2.0 * plane
        return Ghosts(sel, t, b)

    @staticmethod
    def periodic(x: np.ndarray, axis: int, lo: float, hi: float, width: float) -> "Ghosts":
        """Images across a periodic pair of planes lo < hi (period hi − lo) within `width`."""
        period = hi - lo
        low = np.nonzero(x[:, axis] - lo < width)[0]
        high = np.nonzero(hi - x[:, axis] < width)[0]
        src = np.concatenate([low, high])
        b = np.zeros((src.size, 2))
        b[: low.size, axis] = period
        b[low.size:, axis] = -period
        return Ghosts(src, np.ones((src.size, 2)), b)

    @staticmethod
    def concat(*sets: "Ghosts") -> "Ghosts":
        return Ghosts(np.concatenate([g.src for g in sets]), np.concatenate([g.t for g in sets]),
                      np.concatenate([g.b for g in sets]))


@njit(cache=True)
def ghost_positions(x, n_real, src, t, b):
    for g in range(src.shape[0]):
        s = src[g]
        x[n_real + g, 0] = t[g, 0] * x[s, 0] + b[g, 0]
        x[n_real + g, 1] = t[g, 1] * x[s, 1] + b[g, 1]


@njit(cache=True)
def ghost_vectors(v, n_real, src, t):
    for g in range(src.shape[0]):
        s = src[g]
        v[n_real + g, 0] = t[g, 0] * v[s, 0]
        v[n_real + g, 1] = t[g, 1] * v[s, 1]


@njit(cache=True)
def ghost_tensors(a, n_real, src, t):
    """2×2 tensors (n, 2, 2): A_g = T A_s T."""
    for g in range(src.shape[0]):
        s = src[g]
        for p in range(2):
            for q in range(2):
                a[n_real + g, p, q] = t[g, p] * t[g, q] * a[s, p, q]


@njit(cache=True)
def ghost_voigt(s6, n_real, src, t):
    """Voigt (xx, yy, zz, xy, yz, xz) symmetric tensors under T = diag(tx, ty, 1)."""
    for g in range(src.shape[0]):
        s = src[g]
        tx = t[g, 0]
        ty = t[g, 1]
        d = n_real + g
        s6[d, 0] = s6[s, 0]
        s6[d, 1] = s6[s, 1]
        s6[d, 2] = s6[s, 2]
        s6[d, 3] = tx * ty * s6[s, 3]
        s6[d, 4] = ty * s6[s, 4]
        s6[d, 5] = tx * s6[s, 5]


@njit(cache=True)
def ghost_scalars(a, n_real, src):
    for g in range(src.shape[0]):
        a[n_real + g] = a[src[g]]
