"""Detached fragments (debris) of the SPH workpiece, removed (`damage.sph.remove_debris`).

Particles interact only within the kernel support 2h, so a group of particles with no pair
closer than 2h to the rest (a connected component of the pairs closer than 2h) exerts no
force on it. Such a component is debris when it holds no fixed particle and none of its
particles is within `margin` of the tool: chip fragments and powder in flight, which act
on neither the tool nor the workpiece. Its particles are removed: out of the neighbour lists
from the next build on (forced), out of contact (`active` = 0), at rest, their kinetic energy
booked as eroded. Their cumulative stress work stays in the internal energy (the SPH keeps
no per-particle share of it), so the balance closes exactly. The FEM's counterpart is
`fem.debris`; docs/sph.md "Debris removal".
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cfrpcut.analysis.surface import find_root, union_roots
from cfrpcut.engine.tool_sdf import tool_sdf


@njit(cache=True)
def remove_debris(x, v, m, bc, active, start, nbr, removed, support, geom, tool_x, tool_y, margin):
    """Remove the debris components (module docstring); returns (count, kinetic energy J/m).

    start, nbr: the current neighbour lists (radius 2h + skin ≥ every pair closer than
    `support` = 2h); removed (n,) bool, updated; m the engine's (inertial) masses; bc (n, dim)
    the fixed degrees of freedom; tool at (tool_x, tool_y) with `geom` (engine.tool_sdf)."""
    n = x.shape[0]
    parent = np.arange(n)
    rank = np.zeros(n, np.int64)
    s2 = support * support
    for i in range(n):
        if removed[i]:
            continue
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if j > i and not removed[j]:
                dx = x[i, 0] - x[j, 0]
                dy = x[i, 1] - x[j, 1]
                if dx * dx + dy * dy < s2:
                    union_roots(parent, rank, i, j)
    held = np.zeros(n, np.bool_)
    for i in range(n):
        if removed[i]:
            continue
        hold = False
        for d in range(bc.shape[1]):
            hold = hold or bc[i, d] != 0
        if not hold:
            hold = tool_sdf(x[i, 0], x[i, 1], tool_x, tool_y, geom)[0] < margin
        if hold:
            held[find_root(parent, i)] = True
    count = 0
    ke = 0.0
    for i in range(n):
        if not removed[i] and not held[find_root(parent, i)]:
            removed[i] = True
            ke += 0.5 * m[i] * (v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1])
            v[i, 0] = 0.0
            v[i, 1] = 0.0
            active[i] = 0
            count += 1
    return count, ke
