"""Workpiece self-contact in 2D: exposed nodes against exposed element edges, penalty, no
friction (docs/fem.md "Self-contact").

The paper's FE model uses Abaqus' general contact, which also keeps the workpiece from passing
through itself: chip fragments rest on the new surface and are pushed by the tool, and the
faces of a debonded interface press on each other instead of overlapping. Here:

* **Candidate edges** (`candidate_edges`, once per mesh): every edge of every micro-zone element
  (fibre, matrix) with no tie slave on it, with the element across it (same two nodes) and the
  cohesive element bonded to it, if any.
* **Exposed** (every step): an edge of a live element with no live element across it and no
  live cohesive element on it — the free top surface at the start, then every face that
  deletion or a failed interface opens. An exposed node is a node of an exposed edge.
* **Gap**: an exposed node i inside an element (not its own) penetrates each exposed edge p→q
  of that element by g = (x_i − x_p)·n, n the edge's outward normal (away from the element's
  centre), when −g_max < g < 0 (g_max half a seed: a node deeper than that has come in from
  another side) and the node's place along it, ξ = (x_i − x_p)·t/|t|², t = x_q − x_p, lies
  within [−½, 3⁄2]; the edge of least |g| is taken. Inside the element, not "within the
  edge's span [0, 1]": a node at a face's corner node lies inside one of the two elements
  meeting there but, on a slightly bent face, beyond the span of both their face edges (it
  would be picked up only once deep in, with a kick; measured on the two-block test); and a
  node just outside an element crushed thinner than g_max lies within g_max behind its far
  face. ξ is not clamped: the weights (1 − ξ, ξ) below are then the exact gradient of g.
* **Offset** (LS-DYNA's "ignore initial penetration"): the force acts on g − g₀, g₀ per node:
  a new pair starts with g₀ = g (no force: a node found already inside — an edge just exposed
  by a deletion, an element crushed past its neighbour — is not kicked out, only kept from
  going deeper), g₀ follows a node backing out (g₀ ← min(max(g₀, g), 0)). A pair stays on its
  edge while that edge is still a valid one (a face node at the corner of two collinear face
  edges would otherwise flip between them every step, and a re-based offset at each flip
  pumps energy in: −7 % of the kinetic energy over one bounce of the two-block test); one that
  has to move (the node has crossed into the next element) keeps the effective penetration
  its old edge gives at the current positions. A node entering from outside is found
  within a step of crossing, at |g| ≲ |v| dt (nm), so the offset loses little.
* **Not with itself**: elements that share a node with one of i's elements are skipped (in a
  tangled patch near the tool a node can be inside its neighbour; that is the element's
  distortion, not contact).
* **Force**: f = −k (g − g₀) n on i, −(1 − ξ) f on p and −ξ f on q: the three sum to zero
  and have no moment (x_i − x_proj = g n is parallel to f), so momentum and angular momentum
  are kept to round-off; they are −k(g − g₀)∇g exactly (∂g/∂x_i = n, ∂g/∂x_p = −(1 − ξ) n,
  ∂g/∂x_q = −ξ n: the normal's turning adds nothing, its change is along t, which the
  projection cancels), so a pair on one edge at a fixed offset is conservative. k = c m_min / dt_ref², m_min the least
  inertial mass of the three nodes, dt_ref the run's first step: ω·dt_ref ≤ √(2c) for the
  pair. Not the tool contact's k = c m/dt² with the current step: where the step varies from
  one step to the next (slid cohesive faces, docs/fem.md "Stable step of slid, closed faces")
  a pressed pair's stored energy would jump with it. The pair's ω² (physical masses) is
  returned for the step's bound, as the cohesive elements' is.

Forces are returned with the FEM's internal-force sign (the applied force is −fsc), so their
work is booked like the other force kinds (`step.fem_rhs`) as the `self_contact` energy term.
Each exposed node's pair is found in parallel (it writes only its own state), the forces are
added serially in node order: the same sums for any thread count. The per-step cost is a pass
over the candidate edges, the cell search over the exposed nodes and the pairs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# the span of an edge a pair may use: its projection ξ within [−½, 3⁄2] (a node inside an
# element projects beyond its face edge's ends only near a corner of a distorted element)
XI_MIN = -0.5
XI_MAX = 1.5


def candidate_edges(quads, phase, micro_phases, cnodes, cbulk, tie_slaves):
    """(edges (k, 2) node ids in the element's order, owner (k,), across (k,), bond (k,)) of the
    micro-zone elements (phase in micro_phases): `across` the element sharing the edge (−1:
    none), `bond` the cohesive element on it (−1: none). Edges with a tie slave are left out
    (the micro zone's tied boundary is inside the workpiece)."""
    quads = np.asarray(quads, np.int64)
    slave = np.zeros(int(quads.max()) + 1 if quads.size else 0, bool)
    slave[np.asarray(tie_slaves, np.int64)] = True
    micro = np.isin(phase, micro_phases)
    edges, owner = [], []
    for a in range(4):
        edges.append(np.column_stack([quads[:, a], quads[:, (a + 1) % 4]]))
        owner.append(np.arange(quads.shape[0]))
    edges = np.concatenate(edges)
    owner = np.concatenate(owner)
    key = np.sort(edges, axis=1)
    # the element across: the other entry with the same unordered node pair (any phase)
    order = np.lexsort((key[:, 1], key[:, 0]))
    ks = key[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)
    across = -np.ones(edges.shape[0], np.int64)
    i = np.nonzero(same)[0]
    across[order[i]] = owner[order[i + 1]]
    across[order[i + 1]] = owner[order[i]]
    bond = -np.ones(edges.shape[0], np.int64)
    if len(cnodes):
        lookup = {(int(e), min(int(p), int(q)), max(int(p), int(q))): k
                  for k, (e, p, q) in enumerate(zip(owner, edges[:, 0], edges[:, 1]))}
        for c, (am, bm, af, bf) in enumerate(np.asarray(cnodes, np.int64)):
            for e, p, q in ((cbulk[c][0], am, bm), (cbulk[c][1], af, bf)):
                k = lookup.get((int(e), min(p, q), max(p, q)))
                if k is not None:
                    bond[k] = c
    keep = micro[owner] & ~slave[edges[:, 0]] & ~slave[edges[:, 1]]
    return (np.ascontiguousarray(edges[keep]), owner[keep].astype(np.int64),
            across[keep], bond[keep])


@njit(cache=True)
def exposed_edges(owner, across, bond, alive, calive, out):
    """Indices of the exposed candidate edges into out; returns their number."""
    ne = 0
    for k in range(owner.shape[0]):
        if alive[owner[k]] <= 0.0:
            continue
        a = across[k]
        if a >= 0 and alive[a] > 0.0:
            continue
        c = bond[k]
        if c >= 0 and calive[c] > 0.0:
            continue
        out[ne] = k
        ne += 1
    return ne


@njit(cache=True)
def inside_quad(x, quads, e, px, py):
    """Whether (px, py) lies inside element e's current outline (crossing number: any simple
    quadrilateral, convex or not)."""
    inside = False
    for a in range(4):
        p = quads[e, a]
        q = quads[e, (a + 1) % 4]
        y0, y1 = x[p, 1], x[q, 1]
        if (y0 > py) != (y1 > py):
            xc = x[p, 0] + (py - y0) * (x[q, 0] - x[p, 0]) / (y1 - y0)
            if px < xc:
                inside = not inside
    return inside


@njit(cache=True)
def _adjacent(quads, ptr, inc, i, e):
    """Whether element e shares a node with one of node i's elements (or holds i)."""
    for r in range(ptr[i], ptr[i + 1]):
        f = inc[r]
        for a in range(4):
            na = quads[f, a]
            for b in range(4):
                if quads[e, b] == na:
                    return True
    return False


@njit(cache=True)
def edge_frame(x, quads, edges, owner, k):
    """(t_x, t_y, |t|², n_x, n_y) of edge k: t = x_q − x_p and the outward unit normal (away
    from its element's centre; 0 for a degenerate edge)."""
    p, q = edges[k, 0], edges[k, 1]
    e = owner[k]
    tx = x[q, 0] - x[p, 0]
    ty = x[q, 1] - x[p, 1]
    l2 = tx * tx + ty * ty
    ln = math.sqrt(l2) if l2 > 0.0 else 1.0
    nx = ty / ln
    ny = -tx / ln
    cx = 0.25 * (x[quads[e, 0], 0] + x[quads[e, 1], 0] + x[quads[e, 2], 0] + x[quads[e, 3], 0])
    cy = 0.25 * (x[quads[e, 0], 1] + x[quads[e, 1], 1] + x[quads[e, 2], 1] + x[quads[e, 3], 1])
    if nx * (0.5 * (x[p, 0] + x[q, 0]) - cx) + ny * (0.5 * (x[p, 1] + x[q, 1]) - cy) < 0.0:
        nx = -nx
        ny = -ny
    return tx, ty, l2, nx, ny


@njit(cache=True)
def edge_gap(x, quads, edges, owner, k, px, py):
    """(g, ξ, n_x, n_y) of the point (px, py) against edge k: the signed distance along the
    edge's outward normal and the place of its projection along p→q (0 at p, 1 at q; NaN for
    a degenerate edge)."""
    tx, ty, l2, nx, ny = edge_frame(x, quads, edges, owner, k)
    if l2 <= 0.0:
        return 0.0, np.nan, 0.0, 0.0
    p = edges[k, 0]
    dx = px - x[p, 0]
    dy = py - x[p, 1]
    return dx * nx + dy * ny, (dx * tx + dy * ty) / l2, nx, ny


@njit(cache=True, inline="always")
def _cell_slot(ci, cj, nh):
    """Hash-table slot of cell (ci, cj) ≥ 0 (nh a power of two)."""
    return ((ci * 73856093) ^ (cj * 19349663)) & (nh - 1)


@njit(cache=True)
def _node_pair(x, i, edges, owner, quads, ptr, inc, ex, geo, lst, cnt, xmin, ymin, cs, nh, gmax,
               pair, g0, ge):
    """Node i's pair this step (module docstring: the valid edge of least |g|, or last step's
    while it stays valid), its offset and effective penetration updated in place; returns
    (edge or −1, g, ξ, n_x, n_y)."""
    xi, yi = x[i, 0], x[i, 1]
    c = _cell_slot(int((xi - xmin) / cs), int((yi - ymin) / cs), nh)
    best = -1
    bg = 0.0
    bxi = 0.0
    bnx = 0.0
    bny = 0.0
    keep = False                        # last step's edge is still a valid pair: stay on it
    for r in range(cnt[c], cnt[c + 1]):
        jj = lst[r]
        # cheapest tests first: most candidates are outside their edge (g ≥ 0) or far off
        dx = xi - geo[jj, 5]
        dy = yi - geo[jj, 6]
        nxn = geo[jj, 3]
        nyn = geo[jj, 4]
        g = dx * nxn + dy * nyn
        if g >= 0.0 or g <= -gmax or geo[jj, 2] <= 0.0:
            continue
        xi_ = (dx * geo[jj, 0] + dy * geo[jj, 1]) / geo[jj, 2]
        if not (XI_MIN <= xi_ <= XI_MAX):
            continue
        k = ex[jj]
        e = owner[k]
        if not inside_quad(x, quads, e, xi, yi) or _adjacent(quads, ptr, inc, i, e):
            continue
        if keep:
            continue
        if k == pair[i]:
            keep = True
        if keep or best < 0 or -g < -bg:
            best = k
            bg = g
            bxi = xi_
            bnx = nxn
            bny = nyn
    if best < 0:
        pair[i] = -1
        g0[i] = 0.0
        ge[i] = 0.0
        return best, bg, bxi, bnx, bny
    # the offset: a new pair starts without force (g0 = g); one that had to move to another
    # edge keeps the effective penetration its old edge gives now; the offset follows a node
    # backing out
    if pair[i] < 0:
        g0[i] = bg
    elif pair[i] != best:
        g_old = edge_gap(x, quads, edges, owner, pair[i], xi, yi)[0]
        g0[i] = min(bg - min(g_old - g0[i], 0.0), 0.0)
    else:
        g0[i] = min(max(g0[i], bg), 0.0)
    pair[i] = best
    ge[i] = bg - g0[i]
    return best, bg, bxi, bnx, bny


@njit(cache=True, parallel=True)
def self_contact_forces(x, m, m_phys, dt_ref, pen_c, gmax, cell, edges, owner, across, bond, quads,
                        ptr, inc, alive, calive, ex, mark, pair, g0, ge, book, touched, paired,
                        fsc):
    """Self-contact forces (module docstring) into fsc (n, 2), internal-force sign; m the
    inertial and m_phys the physical masses, dt_ref the reference step of the penalty. ex (k,)
    and mark (n,) uint8 (zeros) are scratch; pair (n,) int64 (−1 at the start), g0 and ge (n,)
    float64 (zeros) the per-node contact state: last step's edge, the offset, the effective
    penetration. ptr, inc: the node→element incidence. book (4,) int64: the number of exposed
    edges in ex (−1: not yet found), 1 where alive or calive changed since (ex is found again),
    the rows of fsc written last step (listed in touched, (3n,)) and the nodes in a pair (listed
    in paired, (n,)) — so that a step without deletion passes over the exposed nodes only.
    Returns (pairs, stored penalty energy
    ½ Σ k (g − g0)² [J/m], deepest penetration g of a pair [m], deepest effective one g − g0
    [m], exposed edges, the largest ω² of a pair for the physical masses [1/s²])."""
    for t in range(book[2]):
        fsc[touched[t], 0] = 0.0
        fsc[touched[t], 1] = 0.0
    book[2] = 0
    if book[0] < 0 or book[1] != 0:
        book[0] = exposed_edges(owner, across, bond, alive, calive, ex)
        book[1] = 0
    ne = book[0]
    if ne == 0 or dt_ref <= 0.0:
        for t in range(book[3]):
            i = paired[t]
            pair[i] = -1
            g0[i] = 0.0
            ge[i] = 0.0
        book[3] = 0
        return 0, 0.0, 0.0, 0.0, ne, 0.0
    # each exposed edge's geometry once per step, one row per edge (the search reads nothing
    # else for the candidates it rejects): t = x_q − x_p, |t|², outward unit normal, x_p
    geo = np.empty((ne, 7))
    for j in range(ne):
        k = ex[j]
        p = edges[k, 0]
        tx, ty, l2, nx_, ny_ = edge_frame(x, quads, edges, owner, k)
        geo[j, 0] = tx
        geo[j, 1] = ty
        geo[j, 2] = l2
        geo[j, 3] = nx_
        geo[j, 4] = ny_
        geo[j, 5] = x[p, 0]
        geo[j, 6] = x[p, 1]
    # exposed nodes, in edge order (deterministic)
    nodes = np.empty(2 * ne, np.int64)
    nn = 0
    for j in range(ne):
        for s in range(2):
            i = edges[ex[j], s]
            if mark[i] != 1:
                mark[i] = 1
                nodes[nn] = i
                nn += 1
    xmin = ymin = np.inf                    # the cells' origin: below every exposed node
    for j in range(nn):
        i = nodes[j]
        xmin = min(xmin, x[i, 0])
        ymin = min(ymin, x[i, 1])
    xmin -= gmax
    ymin -= gmax
    # cells `cell` wide, hashed into a table of nh ≥ 4 ne slots: fragments flung far from the
    # cut do not spread the cells (a uniform grid over their box coarsened its cells to hold the
    # whole cut: 0.6 ms a step at 1 400 exposed edges); colliding cells only add candidates
    cs = cell
    nh = 1024
    while nh < 4 * ne:
        nh *= 2
    cnt = np.zeros(nh + 1, np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(nh):
                cnt[c + 1] += cnt[c]
            fill = cnt[:-1].copy()
            lst = np.empty(cnt[nh], np.int64)
        for j in range(ne):
            k = ex[j]
            p, q = edges[k, 0], edges[k, 1]
            i0 = int((min(x[p, 0], x[q, 0]) - gmax - xmin) / cs)
            i1 = int((max(x[p, 0], x[q, 0]) + gmax - xmin) / cs)
            j0 = int((min(x[p, 1], x[q, 1]) - gmax - ymin) / cs)
            j1 = int((max(x[p, 1], x[q, 1]) + gmax - ymin) / cs)
            for cj in range(max(j0, 0), j1 + 1):
                for ci in range(max(i0, 0), i1 + 1):
                    c = _cell_slot(ci, cj, nh)
                    if pass_ == 0:
                        cnt[c + 1] += 1
                    else:
                        lst[fill[c]] = j
                        fill[c] += 1
    pairs = 0
    stored = 0.0
    deepest = 0.0
    deepest_eff = 0.0
    w2 = 0.0
    # a node that was in a pair last step but is no longer exposed leaves it
    for t in range(book[3]):
        i = paired[t]
        if mark[i] == 0:
            pair[i] = -1
            g0[i] = 0.0
            ge[i] = 0.0
    # each exposed node's pair, in parallel (a node reads shared data and writes only its own
    # state and result row); then the forces in node order, serially (thread-independent sums)
    res = np.empty((nn, 4))
    best_k = np.empty(nn, np.int64)
    for j in prange(nn):
        i = nodes[j]
        b, bg, bxi, bnx, bny = _node_pair(x, i, edges, owner, quads, ptr, inc, ex, geo, lst, cnt,
                                          xmin, ymin, cs, nh, gmax, pair, g0, ge)
        best_k[j] = b
        res[j, 0] = bg
        res[j, 1] = bxi
        res[j, 2] = bnx
        res[j, 3] = bny
    npd = 0
    nt = 0
    for j in range(nn):
        best = best_k[j]
        if best < 0:
            continue
        i = nodes[j]
        paired[npd] = i
        npd += 1
        bg, bxi, bnx, bny = res[j, 0], res[j, 1], res[j, 2], res[j, 3]
        geff = ge[i]
        deepest = max(deepest, -bg)
        if geff >= 0.0:
            continue
        p, q = edges[best, 0], edges[best, 1]
        kp = pen_c * min(m[i], min(m[p], m[q])) / (dt_ref * dt_ref)
        w2 = max(w2, kp * (1.0 / m_phys[i] + 1.0 / min(m_phys[p], m_phys[q])))
        fn = -kp * geff                    # > 0: pushes i out along n
        fsc[i, 0] -= fn * bnx
        fsc[i, 1] -= fn * bny
        fsc[p, 0] += (1.0 - bxi) * fn * bnx
        fsc[p, 1] += (1.0 - bxi) * fn * bny
        fsc[q, 0] += bxi * fn * bnx
        fsc[q, 1] += bxi * fn * bny
        touched[nt] = i
        touched[nt + 1] = p
        touched[nt + 2] = q
        nt += 3
        pairs += 1
        stored += 0.5 * kp * geff * geff
        deepest_eff = max(deepest_eff, -geff)
    for j in range(nn):
        mark[nodes[j]] = 0
    book[2] = nt
    book[3] = npd
    return pairs, stored, deepest, deepest_eff, ne, w2
