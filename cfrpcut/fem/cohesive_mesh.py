"""Zero-thickness cohesive elements on every fibre–matrix interface of a quad mesh.

Every node on a fibre–matrix edge gets a twin: matrix elements keep the original node, fibre
elements take the twin. Nodes that also touch an element of another phase (an EHM zone meshed
conformingly) or that are tie slaves (``split_two_zone``) are not split: the interface is
pinned there, and the cohesive element at that end has one shared node. Each interface edge becomes one 4-node cohesive element

    nodes (a_m, b_m, a_f, b_f):  a_m → b_m is the edge as the matrix element runs it
                                 (counter-clockwise, matrix on its left); a_f, b_f are the
                                 fibre-side twins at the same positions;
    bulk (matrix element, fibre element);
    normal: unit, from the matrix into the fibre (the matrix element's outward normal);
    length: the edge length (its area per unit width).

Failure by connectivity (the paper's VUSDFLD): a cohesive element fails when a bulk element it
is attached to is deleted — ``fail_by_connectivity``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from cfrpcut.fem.mesh import FIBRE, MATRIX
from cfrpcut.fem.quality import edge_adjacency


@dataclass
class CohesiveMesh:
    """The split bulk mesh and its cohesive elements (µm)."""

    nodes_um: np.ndarray        # (n', 2): original nodes, then the twins
    quads: np.ndarray           # (m, 4): connectivity with fibre elements on the twins
    phase: np.ndarray           # (m,) as the input mesh
    node_parent: np.ndarray     # (n',) original node of each node (itself for originals)
    cohesive_nodes: np.ndarray  # (k, 4) int64: a_m, b_m, a_f, b_f
    cohesive_bulk: np.ndarray   # (k, 2) int64: matrix element, fibre element
    cohesive_normal: np.ndarray  # (k, 2) unit normal, matrix → fibre
    cohesive_length_um: np.ndarray  # (k,)

    @property
    def n_cohesive(self) -> int:
        return int(self.cohesive_nodes.shape[0])


def split_interfaces(mesh, keep_nodes=None) -> CohesiveMesh:
    """Duplicate the nodes along every fibre–matrix interface of ``mesh`` (a QuadMesh).

    keep_nodes: node ids never split (besides those touching a non-fibre/matrix element) —
    for a tied two-zone mesh pass ``tie.slaves`` (see ``split_two_zone``), so that every
    micro-zone bottom node stays one slave node.
    """
    nodes, quads, phase = mesh.nodes_um, mesh.quads, mesh.phase
    n = nodes.shape[0]
    edges, elems, locs = edge_adjacency(quads)
    inner = elems[:, 1] >= 0
    p0 = np.where(inner, phase[elems[:, 0]], -1)
    p1 = np.where(inner, phase[elems[:, 1].clip(0)], -1)
    is_int = inner & (((p0 == MATRIX) & (p1 == FIBRE)) | ((p0 == FIBRE) & (p1 == MATRIX)))
    ie, iel, ilo = edges[is_int], elems[is_int], locs[is_int]
    # which interface nodes may split: only those whose elements are all matrix or fibre
    other = np.zeros(n, dtype=bool)
    bad = (phase != MATRIX) & (phase != FIBRE)
    other[np.unique(quads[bad])] = True
    if keep_nodes is not None:
        other[np.asarray(keep_nodes, dtype=np.int64)] = True
    cand = np.unique(ie)
    split = cand[~other[cand]]
    twin = -np.ones(n, dtype=np.int64)
    twin[split] = n + np.arange(len(split))
    new_quads = quads.copy()
    fib = phase == FIBRE
    q = new_quads[fib]
    tw = twin[q]
    new_quads[fib] = np.where(tw >= 0, tw, q)
    node_parent = np.concatenate([np.arange(n), split]).astype(np.int64)
    new_nodes = nodes[node_parent]
    # cohesive elements in the order of the sorted edge list (deterministic)
    k = len(ie)
    cn = np.empty((k, 4), dtype=np.int64)
    bulk = np.empty((k, 2), dtype=np.int64)
    for r in range(k):
        e0, e1 = iel[r]
        l0, l1 = ilo[r]
        if phase[e0] == MATRIX:
            em, lm, ef = e0, l0, e1
        else:
            em, lm, ef = e1, l1, e0
        a, b = quads[em, lm], quads[em, (lm + 1) % 4]
        cn[r] = (a, b, twin[a] if twin[a] >= 0 else a, twin[b] if twin[b] >= 0 else b)
        bulk[r] = (em, ef)
    d = nodes[cn[:, 1]] - nodes[cn[:, 0]]
    length = np.linalg.norm(d, axis=1)
    normal = np.stack([d[:, 1], -d[:, 0]], axis=1) / length[:, None]
    return CohesiveMesh(new_nodes, new_quads, phase.copy(), node_parent, cn, bulk, normal, length)


def split_two_zone(tz) -> CohesiveMesh:
    """``split_interfaces`` of a TwoZoneMesh, the tie's slave nodes pinned (not split).

    Node ids of the original mesh are unchanged (twins are appended), so ``tz.tie`` stays valid.
    """
    return split_interfaces(tz.mesh, keep_nodes=tz.tie.slaves)


@njit(cache=True, parallel=True)
def fail_by_connectivity(bulk_alive, cohesive_bulk, cohesive_alive):
    """cohesive_alive[c] = 0 where either attached bulk element is deleted (alive ≤ 0); in place."""
    for c in prange(cohesive_bulk.shape[0]):
        if bulk_alive[cohesive_bulk[c, 0]] <= 0.0 or bulk_alive[cohesive_bulk[c, 1]] <= 0.0:
            cohesive_alive[c] = 0.0
