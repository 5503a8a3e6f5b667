"""Neighbour search for 2D SPH: a uniform cell list built by counting sort, Verlet lists with a skin.

Pure kernels (arrays in, arrays out) plus one small orchestration class, `VerletList`.

- `cell_sort(x, cell)`: stable counting sort of the particles by cell (row-major, y slow).
  The permutation it returns is also what the engine uses to reorder the particle arrays so
  that neighbours sit in cache (`order`), applied at rebuilds only (indices change there).
- `build_verlet(x, r_list)`: compressed neighbour lists (CSR: `start` (n+1,), `nbr` (nnz,)) of
  every pair with |x_i − x_j| < r_list, self excluded. Each particle's list is *gathered* by
  one thread in a fixed order (cells in row-major order, particles in sorted order inside a
  cell), so the lists — and every sum over them — are identical for any thread count.
- Skin: the list radius is r_list = 2h + skin. The list stays valid while no particle moved
  more than skin/2 since the build (two particles then approach by < skin). The decision
  uses the exact maximum displacement (a max reduction is order-independent, so the
  schedule is deterministic and does not depend on how the steps are blocked).
"""

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def cell_of(px, py, x0, y0, cell, ncx, ncy):
    """Cell indices (ix, iy) of a point, clamped to the grid; NaN goes to 0 (no fastmath here)."""
    fx = (px - x0) / cell
    fy = (py - y0) / cell
    if not (fx >= 0.0):
        fx = 0.0
    if not (fy >= 0.0):
        fy = 0.0
    if fx > ncx - 1:
        fx = ncx - 1
    if fy > ncy - 1:
        fy = ncy - 1
    return int(fx), int(fy)


@njit(cache=True)
def cell_sort(x, cell):
    """Counting sort of particles x (n, 2) into square cells of side `cell` (m).

    Returns (order, cell_start, ncx, ncy, x0, y0, cell): `order` (n,) particle indices sorted by
    cell, stable (ascending index within a cell); particles of cell c are
    order[cell_start[c]:cell_start[c + 1]]; cell c = iy * ncx + ix with
    ix = floor((x − x0)/cell), x0, y0 the lower-left corner of the grid; `cell` is the cell
    side used (the one asked for, doubled while the grid would exceed 4n + 1024 cells).
    """
    n = x.shape[0]
    x0 = 1e300
    y0 = 1e300
    x1 = -1e300
    y1 = -1e300
    for i in range(n):
        # bounds over finite positions only (a NaN/inf particle is the health check's business;
        # here it must neither hang the grid sizing nor index out of range: it goes to cell 0)
        if not (abs(x[i, 0]) < 1e300 and abs(x[i, 1]) < 1e300):
            continue
        if x[i, 0] < x0:
            x0 = x[i, 0]
        if x[i, 0] > x1:
            x1 = x[i, 0]
        if x[i, 1] < y0:
            y0 = x[i, 1]
        if x[i, 1] > y1:
            y1 = x[i, 1]
    if x1 < x0:
        x0 = 0.0
        y0 = 0.0
        x1 = 0.0
        y1 = 0.0
    # a far-flung particle must not blow up the grid: grow the cell (a coarser grid only
    # costs time, never correctness, since cell >= the search radius stays true)
    while ((x1 - x0) / cell + 1.0) * ((y1 - y0) / cell + 1.0) > 4.0 * n + 1024.0:
        cell *= 2.0
    ncx = int((x1 - x0) / cell) + 1
    ncy = int((y1 - y0) / cell) + 1
    ncell = ncx * ncy
    cid = np.empty(n, dtype=np.int64)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        ix, iy = cell_of(x[i, 0], x[i, 1], x0, y0, cell, ncx, ncy)
        c = iy * ncx + ix
        cid[i] = c
        count[c + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    cell_start = count.copy()
    fill = count[:ncell].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cid[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, cell_start, ncx, ncy, x0, y0, cell


@njit(cache=True)
def build_verlet(x, r_list):
    """Verlet lists of all pairs closer than r_list (m), self excluded, as CSR (start, nbr)."""
    return build_verlet_within(x, r_list, np.ones(x.shape[0], np.bool_))


@njit(cache=True, parallel=True)
def build_verlet_within(x, r_list, use):
    """`build_verlet` over the particles with use[i] only: a particle outside `use` (removed
    debris) has an empty list and is in no other's.

    Gather per particle (prange over i, no shared writes): the count pass and the fill pass
    visit the 3×3 surrounding cells in the same fixed order, so the lists do not depend on
    the number of threads.
    """
    n = x.shape[0]
    order, cell_start, ncx, ncy, x0, y0, cell = cell_sort(x, r_list)
    r2 = r_list * r_list
    count = np.zeros(n + 1, dtype=np.int64)
    for i in prange(n):
        if not use[i]:
            continue
        ix, iy = cell_of(x[i, 0], x[i, 1], x0, y0, cell, ncx, ncy)
        k = 0
        for cy in range(max(iy - 1, 0), min(iy + 2, ncy)):
            for cx in range(max(ix - 1, 0), min(ix + 2, ncx)):
                c = cy * ncx + cx
                for s in range(cell_start[c], cell_start[c + 1]):
                    j = order[s]
                    if j == i or not use[j]:
                        continue
                    dx = x[i, 0] - x[j, 0]
                    dy = x[i, 1] - x[j, 1]
                    if dx * dx + dy * dy < r2:
                        k += 1
        count[i + 1] = k
    for i in range(n):
        count[i + 1] += count[i]
    start = count
    nbr = np.empty(start[n], dtype=np.int64)
    for i in prange(n):
        if not use[i]:
            continue
        ix, iy = cell_of(x[i, 0], x[i, 1], x0, y0, cell, ncx, ncy)
        k = start[i]
        for cy in range(max(iy - 1, 0), min(iy + 2, ncy)):
            for cx in range(max(ix - 1, 0), min(ix + 2, ncx)):
                c = cy * ncx + cx
                for s in range(cell_start[c], cell_start[c + 1]):
                    j = order[s]
                    if j == i or not use[j]:
                        continue
                    dx = x[i, 0] - x[j, 0]
                    dy = x[i, 1] - x[j, 1]
                    if dx * dx + dy * dy < r2:
                        nbr[k] = j
                        k += 1
    return start, nbr


@njit(cache=True)
def max_displacement(x, x_ref):
    """max_i |x_i − x_ref,i| (m). Serial: exact and independent of threads."""
    m2 = 0.0
    for i in range(x.shape[0]):
        dx = x[i, 0] - x_ref[i, 0]
        dy = x[i, 1] - x_ref[i, 1]
        d2 = dx * dx + dy * dy
        if d2 > m2:
            m2 = d2
    return math.sqrt(m2)


@njit(cache=True)
def verlet_maintain(x, x_ref, start, nbr, r_list, skin):
    """The rebuild decision and rebuild, callable from a jitted block loop.

    Rebuilds (and copies x into x_ref) when skin == 0 or max |x − x_ref| ≥ skin/2; returns
    (start, nbr, rebuilt). x_ref must have the shape of x.
    """
    if skin <= 0.0 or max_displacement(x, x_ref) >= 0.5 * skin:
        start, nbr = build_verlet(x, r_list)
        x_ref[:, :] = x
        return start, nbr, True
    return start, nbr, False


class VerletList:
    """Verlet lists with a skin: `update(x)` rebuilds only when needed.

    Example
    -------
    >>> import numpy as np
    >>> g = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), -1).reshape(-1, 2) * 1e-6
    >>> vl = VerletList(h=1.3e-6, skin=0.3e-6)
    >>> vl.update(g)          # first call builds
    True
    >>> vl.update(g + 1e-8)   # moved 0.01 spacing < skin/2: kept
    False

    Attributes: `start`, `nbr` (CSR lists), `r_list` = 2h + skin, `builds` (count).
    The rebuild decision is a function of the positions only (max displacement ≥ skin/2),
    hence deterministic; the engine may add a fixed step interval on top (by step number).
    """

    def __init__(self, h: float, skin: float, support: float = 2.0):
        if not (h > 0.0 and skin >= 0.0):
            raise ValueError(f"h = {h}, skin = {skin}: need h > 0 and skin >= 0 (m)")
        self.h = float(h)
        self.skin = float(skin)
        self.r_list = support * self.h + self.skin
        self.start = None
        self.nbr = None
        self.x_ref = None
        self.builds = 0

    def needs_rebuild(self, x: np.ndarray) -> bool:
        if self.x_ref is None or self.x_ref.shape != x.shape:
            return True
        if self.skin == 0.0:
            return True
        return max_displacement(x, self.x_ref) >= 0.5 * self.skin

    def build(self, x: np.ndarray) -> None:
        self.start, self.nbr = build_verlet(x, self.r_list)
        self.x_ref = x.copy()
        self.builds += 1

    def update(self, x: np.ndarray) -> bool:
        """Rebuild if a particle moved ≥ skin/2 since the last build; True if rebuilt."""
        if self.needs_rebuild(x):
            self.build(x)
            return True
        return False

    def mean_neighbours(self) -> float:
        n = self.start.shape[0] - 1
        return float(self.start[n]) / max(n, 1)


@njit(cache=True, parallel=True)
def carry_pair_state(start_old, nbr_old, val_old, start, nbr, val):
    """Per-pair state across a list rebuild: val[k] of the new entry (i, j) = val_old of the
    same pair in the old lists, zero for a pair that is new. Rows in parallel; a linear search
    of the old row (≈ 30 entries) per new entry."""
    n = start.shape[0] - 1
    m = val.shape[1]
    for i in prange(n):
        a = start_old[i]
        b = start_old[i + 1]
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            for c in range(m):
                val[k, c] = 0.0
            for ko in range(a, b):
                if nbr_old[ko] == j:
                    for c in range(m):
                        val[k, c] = val_old[ko, c]
                    break
