"""Detached fragments (debris) of the FE workpiece, found for removal (`damage.fem.remove_debris`).

A fragment is a connected component of nodes — joined by live quads, intact cohesive
elements and tie rows — that holds no fixed node (it is no longer part of the clamped
workpiece) and none of whose nodes touches the tool (penetration > 0) or another part of the
workpiece (a self-contact force): debris in flight, which no longer acts on the forces. Its
elements are removed like deleted ones (fem.step, step 4: stored and hourglass energy, the
cohesive neighbours' energy and the nodes' kinetic energy booked as eroded), so the balance
still closes. An experiment on the quasi-static flags (docs/fem.md "Debris removal"): in the
shipped runs most of the kinetic energy at 45° and 135° is in such fragments.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cfrpcut.analysis.surface import label_elements_within

# steps between two searches: at the fragments' 70–100 m/s and a 35 ps step, 100 steps are
# 0.25–0.35 µm of flight, a third of a seed (docs/fem.md "Debris removal")
DEBRIS_EVERY_STEPS = 100


def connectivity_links(quads, cohesive_nodes, tie_slaves, tie_masters, tie_weights) -> np.ndarray:
    """(m + nc + ns, 4) node rows that join nodes into one body: the quads, the cohesive
    elements (same order), then each tie slave with the master nodes it follows (-1 pads)."""
    quads = np.asarray(quads, np.int64)
    coh = np.asarray(cohesive_nodes, np.int64).reshape(-1, 4)
    ns = len(tie_slaves)
    tie = np.full((ns, 4), -1, np.int64)
    tie[:, 0] = tie_slaves
    w = np.asarray(tie_weights).reshape(ns, 2)
    m = np.asarray(tie_masters, np.int64).reshape(ns, 2)
    tie[:, 1:3] = np.where(w > 0.0, m, -1)
    return np.ascontiguousarray(np.concatenate([quads, coh, tie]))


@njit(cache=True)
def mark_debris(links, alive, calive, fixed, pen, f_sc, doomed):
    """doomed[e] = True for every live quad e of a detached, untouched component (module
    docstring); returns how many were marked. links from `connectivity_links`; alive (m,),
    calive (nc,) > 0 for live quads and intact cohesive elements; fixed (n, dim) the engine's
    prescribed degrees of freedom; pen (n,) tool penetration; f_sc (n, 2) self-contact force."""
    n = pen.shape[0]
    m = alive.shape[0]
    nc = calive.shape[0]
    use_link = np.ones(links.shape[0], np.bool_)
    for e in range(m):
        use_link[e] = alive[e] > 0.0
    for c in range(nc):
        use_link[m + c] = calive[c] > 0.0
    lab = label_elements_within(n, links, use_link, np.ones(n, np.bool_))
    k = 0
    for i in range(n):
        if lab[i] + 1 > k:
            k = lab[i] + 1
    keep = np.zeros(k, np.bool_)
    for i in range(n):
        if lab[i] < 0:
            continue
        held = pen[i] > 0.0 or f_sc[i, 0] != 0.0 or f_sc[i, 1] != 0.0
        for d in range(fixed.shape[1]):
            held = held or fixed[i, d] != 0
        if held:
            keep[lab[i]] = True
    count = 0
    for e in range(m):
        if alive[e] > 0.0 and not doomed[e]:
            li = lab[links[e, 0]]
            if li >= 0 and not keep[li]:
                doomed[e] = True
                count += 1
    return count
