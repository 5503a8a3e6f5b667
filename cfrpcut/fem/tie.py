"""Tie between a fine (slave) and a coarse (master) mesh face: slave nodes interpolate the master face.

Each slave node lies on one master edge (a, b) at the parameter t: x_s = (1 − t) x_a + t x_b,
likewise v_s. The slave's force and (at set-up) its mass go to the master nodes with the same
weights, so momentum is conserved and the constraint forces do no work (the slave moves
exactly with the interpolated master motion). DESIGN.md, "Tie between a fine and a coarse zone".

Kernels are race-free: ``tie_gather`` runs per master node over its slaves (CSR), and
``tie_interpolate`` per slave.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass
class Tie:
    slaves: np.ndarray        # (ns,) slave node ids
    masters: np.ndarray       # (ns, 2) master node ids of the edge each slave lies on
    weights: np.ndarray       # (ns, 2) interpolation weights (1 − t, t)
    m_ptr: np.ndarray         # CSR over master_nodes: slaves (entries) of each master
    m_nodes: np.ndarray       # (nm,) master node ids (unique, sorted)
    m_entry_slave: np.ndarray  # (nnz,) slave row k
    m_entry_weight: np.ndarray  # (nnz,) its weight for this master


def tie_of(slaves, masters, weights) -> Tie:
    """The Tie of slaves on master edges with their weights, with the CSR over the master nodes
    (entries sorted by master, then slave: a fixed gather order)."""
    flat_m = masters.ravel()
    flat_w = weights.ravel()
    flat_s = np.repeat(np.arange(len(slaves)), 2)
    keep = flat_w > 0.0
    flat_m, flat_w, flat_s = flat_m[keep], flat_w[keep], flat_s[keep]
    order = np.lexsort((flat_s, flat_m))
    flat_m, flat_w, flat_s = flat_m[order], flat_w[order], flat_s[order]
    m_nodes, counts = np.unique(flat_m, return_counts=True)
    ptr = np.zeros(len(m_nodes) + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    return Tie(slaves, masters, weights, ptr, m_nodes.astype(np.int64), flat_s.astype(np.int64), flat_w)


def build_tie(nodes, slave_ids, master_edges, tol=1e-9) -> Tie:
    """Tie each slave node to the master edge it lies on.

    nodes (n, 2); slave_ids (ns,); master_edges (ne, 2) node pairs of the master face.
    A slave must lie on a master edge within tol·(edge length); raises ValueError otherwise.
    """
    slave_ids = np.asarray(slave_ids, dtype=np.int64)
    master_edges = np.asarray(master_edges, dtype=np.int64)
    a = nodes[master_edges[:, 0]]
    b = nodes[master_edges[:, 1]]
    ab = b - a
    l2 = np.sum(ab * ab, axis=1)
    masters = np.empty((len(slave_ids), 2), dtype=np.int64)
    weights = np.empty((len(slave_ids), 2))
    for k, s in enumerate(slave_ids):
        p = nodes[s]
        t = np.sum((p - a) * ab, axis=1) / l2
        tc = np.clip(t, 0.0, 1.0)
        d = np.linalg.norm(a + tc[:, None] * ab - p, axis=1)
        j = int(np.argmin(d))          # first minimum: deterministic at shared end points
        if d[j] > tol * np.sqrt(l2[j]):
            raise ValueError(f"slave node {s} at {p.tolist()} is not on the master face (distance {d[j]:.3g})")
        masters[k] = master_edges[j]
        weights[k] = (1.0 - tc[j], tc[j])
    return tie_of(slave_ids, masters, weights)


@njit(cache=True)
def tie_gather(values, slaves, m_ptr, m_nodes, m_entry_slave, m_entry_weight):
    """values[master] += Σ w · values[slave] (per master node, in the fixed order of its
    entries), then values[slaves] = 0.

    values: (n, k) — nodal forces (k = 2) or masses as (n, 1). Serial, as `tie_interpolate`:
    the tie is a boundary of a few hundred nodes, less work than starting a parallel region
    (≈ 20 µs each with passive OpenMP workers, docs/performance.md).
    """
    k = values.shape[1]
    for i in range(m_nodes.shape[0]):
        node = m_nodes[i]
        for c in range(k):
            s = 0.0
            for e in range(m_ptr[i], m_ptr[i + 1]):
                s += m_entry_weight[e] * values[slaves[m_entry_slave[e]], c]
            values[node, c] += s
    for j in range(slaves.shape[0]):
        for c in range(k):
            values[slaves[j], c] = 0.0


@njit(cache=True)
def tie_interpolate(values, slaves, masters, weights):
    """values[slave] = w0 · values[m0] + w1 · values[m1] (positions or velocities); serial
    (see `tie_gather`)."""
    k = values.shape[1]
    for j in range(slaves.shape[0]):
        for c in range(k):
            values[slaves[j], c] = (weights[j, 0] * values[masters[j, 0], c]
                                    + weights[j, 1] * values[masters[j, 1], c])
