"""Workpiece self-contact in 2D: exposed nodes against exposed element edges, penalty, no
friction (docs/fem.md "Self-contact").

The paper's FE model uses Abaqus' general contact, which also keeps the workpiece from passing
through itself: chip fragments rest on the new surface and are pushed by the tool, and the
faces of a debonded interface press on each other instead of overlapping. Here:

* **Candidate edges** (`candidate_edges`, once per mesh): every edge of every micro-zone element
  (fibre, matrix) with no tie slave on it, with the element across it (same two nodes) and the
  cohesive element bonded to it, if any.
* **Exposed** (found again after every deletion): an edge of a live element with no live
  element across it and no live cohesive element on it — the free top surface at the start,
  then every face that deletion or a failed interface opens. An exposed node is a node of an exposed edge.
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

* **Candidate lists** (Verlet lists with a skin s): a valid pair has the node within gmax of
  the edge's segment p − ½t … q + ½t. Each exposed node lists the exposed edges whose box
  (that segment's, grown by gmax + s) held it at the build, less those of elements sharing a
  node with its own; the segment's ends move at most twice as far as the nodes, so the lists
  hold every valid pair until an exposed node has moved s/3, and are built again then or
  when the exposed set changes. Lists in edge order: the result does not depend on s.

Forces are returned with the FEM's internal-force sign (the applied force is −fsc), so their
work is booked like the other force kinds (`step.fem_rhs`) as the `self_contact` energy term.
The listed nodes' pairs are found in parallel (each writes only its own state), the forces are
added serially in node order: the same sums for any thread count.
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


# book (int64): the contact's bookkeeping between steps
B_NE = 0        # exposed edges in ex (−1: not yet found)
B_DIRTY = 1     # 1: alive or calive changed since (ex and the exposed nodes are found again)
B_NT = 2        # force rows written last step (listed in touched)
B_NPD = 3       # nodes in a pair (listed in paired)
B_NN = 4        # exposed nodes (listed in nodes)
B_NACT = 5      # exposed nodes with candidates (listed in act, their lists in vptr/vlist)
B_NREF = 6      # exposed edges on some list (listed in refd)
B_VALID = 7     # 1: the lists hold (built at xref, no exposed node has moved a third of the skin)
B_BUILDS = 8    # lists built so far (diagnostic)
NBOOK = 9


def contact_state(n: int, k: int) -> dict:
    """The per-run state arrays of `self_contact_forces` for n nodes and k candidate edges, in
    its argument order (ex … refd)."""
    book = np.zeros(NBOOK, np.int64)
    book[B_NE] = -1
    book[B_DIRTY] = 1
    return dict(ex=np.zeros(k, np.int64), mark=np.zeros(n, np.uint8), pair=-np.ones(n, np.int64),
                g0=np.zeros(n), ge=np.zeros(n), book=book, touched=np.zeros(3 * n, np.int64),
                paired=np.zeros(n, np.int64), nodes=np.zeros(n, np.int64), xref=np.zeros((n, 2)),
                act=np.zeros(n, np.int64), vptr=np.zeros(n + 1, np.int64),
                vlist=np.zeros(VLIST_PER_NODE * n, np.int64), refd=np.zeros(k, np.int64))


# capacity of the candidate lists per node of the mesh (a build that needs more keeps its lists
# for one step only: correct, slower)
VLIST_PER_NODE = 8
# below this many nodes with candidates the pairs are found serially (a parallel region costs
# ~20 µs to start, docs/performance.md "FEM cutting step on two threads")
PARALLEL_MIN = 256


@njit(cache=True)
def _collect_nodes(edges, ex, ne, mark, nodes):
    """The exposed nodes, in edge order (deterministic), into nodes (marked in mark); their
    number."""
    nn = 0
    for j in range(ne):
        for s in range(2):
            i = edges[ex[j], s]
            if mark[i] != 1:
                mark[i] = 1
                nodes[nn] = i
                nn += 1
    return nn


@njit(cache=True)
def _listed(xi, yi, i, box, quads, ptr, inc, e):
    """Whether node i at (xi, yi) goes on the list of an edge of element e with reach box
    (x0, x1, y0, y1): inside the box, and e shares no node with i's elements."""
    if not (box[0] <= xi <= box[1] and box[2] <= yi <= box[3]):
        return False
    return not _adjacent(quads, ptr, inc, i, e)


@njit(cache=True)
def _scan_cell(xi, yi, i, lst, r0, r1, box, quads, ptr, inc, owner, ex, out, w):
    """The edges of one cell's entries lst[r0:r1] that list node i (`_listed`; an edge entered
    twice in a row counted once), written to out[w:] when w ≥ 0; their number."""
    k = 0
    last = -1
    for r in range(r0, r1):
        j = lst[r]
        if j != last and _listed(xi, yi, i, box[j], quads, ptr, inc, owner[ex[j]]):
            last = j
            if w >= 0:
                out[w + k] = j
            k += 1
    return k


@njit(cache=True, parallel=True)
def _build_lists(x, edges, owner, quads, ptr, inc, ex, ne, nodes, nn, reach, cell, act, vptr,
                 vlist):
    """Each exposed node's candidate edges (module docstring, "Candidate lists"): the exposed
    edges j (ascending) whose reach box holds the node and whose element shares no node with
    the node's own. Returns (active nodes, list entries, the lists' array): act[:nact] the
    nodes with candidates, in nodes order, their lists lst[vptr[a]:vptr[a + 1]]; lst is vlist
    where the entries fit, else a new array."""
    # reach box of each edge: the segment p − ½t … q + ½t (ξ ∈ [−½, 3⁄2]) widened by `reach`
    box = np.empty((ne, 4))
    for j in range(ne):
        p, q = edges[ex[j], 0], edges[ex[j], 1]
        ax = 1.5 * x[p, 0] - 0.5 * x[q, 0]
        ay = 1.5 * x[p, 1] - 0.5 * x[q, 1]
        bx = 1.5 * x[q, 0] - 0.5 * x[p, 0]
        by = 1.5 * x[q, 1] - 0.5 * x[p, 1]
        box[j, 0] = min(ax, bx) - reach
        box[j, 1] = max(ax, bx) + reach
        box[j, 2] = min(ay, by) - reach
        box[j, 3] = max(ay, by) + reach
    xmin = ymin = np.inf                    # the cells' origin: below every box and node
    for j in range(ne):
        xmin = min(xmin, box[j, 0])
        ymin = min(ymin, box[j, 2])
    for a in range(nn):
        xmin = min(xmin, x[nodes[a], 0])
        ymin = min(ymin, x[nodes[a], 1])
    # cells `cell` wide, hashed into a table of nh ≥ 4 ne slots: fragments flung far from the
    # cut do not spread the cells (a uniform grid over their box coarsened its cells to hold the
    # whole cut); colliding cells only add entries the box test rejects
    nh = 1024
    while nh < 4 * ne:
        nh *= 2
    cnt = np.zeros(nh + 1, np.int64)
    fill = np.empty(nh, np.int64)
    lst = np.empty(0, np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(nh):
                cnt[c + 1] += cnt[c]
            fill[:] = cnt[:-1]
            lst = np.empty(cnt[nh], np.int64)
        for j in range(ne):
            i0 = int((box[j, 0] - xmin) / cell)
            i1 = int((box[j, 1] - xmin) / cell)
            j0 = int((box[j, 2] - ymin) / cell)
            j1 = int((box[j, 3] - ymin) / cell)
            for cj in range(j0, j1 + 1):
                for ci in range(i0, i1 + 1):
                    c = _cell_slot(ci, cj, nh)
                    if pass_ == 0:
                        cnt[c + 1] += 1
                    else:
                        lst[fill[c]] = j
                        fill[c] += 1
    # two passes over the nodes, in parallel (each writes only its own rows): count, then fill
    count = np.zeros(nn, np.int64)
    slot = np.empty(nn, np.int64)
    for a in prange(nn):
        i = nodes[a]
        xi, yi = x[i, 0], x[i, 1]
        c = _cell_slot(int((xi - xmin) / cell), int((yi - ymin) / cell), nh)
        slot[a] = c
        count[a] = _scan_cell(xi, yi, i, lst, cnt[c], cnt[c + 1], box, quads, ptr, inc, owner, ex,
                              count, -1)
    nact = 0
    vptr[0] = 0
    rank = np.empty(nn, np.int64)
    for a in range(nn):
        rank[a] = nact
        if count[a] > 0:
            act[nact] = nodes[a]
            vptr[nact + 1] = vptr[nact] + count[a]
            nact += 1
    total = vptr[nact]
    out = vlist if total <= vlist.shape[0] else np.empty(total, np.int64)
    for a in prange(nn):
        if count[a] == 0:
            continue
        i = nodes[a]
        xi, yi = x[i, 0], x[i, 1]
        c = slot[a]
        _scan_cell(xi, yi, i, lst, cnt[c], cnt[c + 1], box, quads, ptr, inc, owner, ex, out,
                   vptr[rank[a]])
    return nact, total, out


@njit(cache=True)
def _node_pair(x, i, edges, owner, quads, ex, geo, lst, r0, r1, gmax, pair, g0, ge):
    """Node i's pair this step among its candidates lst[r0:r1] (module docstring: the valid
    edge of least |g|, or last step's while it stays valid), its offset and effective
    penetration updated in place; returns (edge or −1, g, ξ, n_x, n_y)."""
    xi, yi = x[i, 0], x[i, 1]
    best = -1
    bg = 0.0
    bxi = 0.0
    bnx = 0.0
    bny = 0.0
    keep = False                        # last step's edge is still a valid pair: stay on it
    for r in range(r0, r1):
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
        if not inside_quad(x, quads, owner[k], xi, yi):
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


@njit(cache=True)
def _pair_row(a, x, act, edges, owner, quads, ex, geo, lst, vptr, gmax, pair, g0, ge, best_k,
              res):
    """The a-th listed node's pair into best_k[a] and res[a] = (g, ξ, n_x, n_y)."""
    b, bg, bxi, bnx, bny = _node_pair(x, act[a], edges, owner, quads, ex, geo, lst, vptr[a],
                                      vptr[a + 1], gmax, pair, g0, ge)
    best_k[a] = b
    res[a, 0] = bg
    res[a, 1] = bxi
    res[a, 2] = bnx
    res[a, 3] = bny


@njit(cache=True)
def _leave(i, pair, g0, ge):
    pair[i] = -1
    g0[i] = 0.0
    ge[i] = 0.0


@njit(cache=True, parallel=True)
def self_contact_forces(x, m, m_phys, dt_ref, pen_c, gmax, skin, cell, edges, owner, across, bond,
                        quads, ptr, inc, alive, calive, ex, mark, pair, g0, ge, book, touched,
                        paired, nodes, xref, act, vptr, vlist, refd, fsc):
    """Self-contact forces (module docstring) into fsc (n, 2), internal-force sign; m the
    inertial and m_phys the physical masses, dt_ref the reference step of the penalty, skin the
    candidate lists' margin. ex … refd: the per-run state (`contact_state`; book's entries
    `B_*`): the exposed edges, the nodes' pairs (last step's edge, the offset g0, the
    effective penetration ge), the force rows written and the nodes paired last step, the
    exposed nodes and their candidate lists with the positions they were built at. A step
    without deletion whose exposed nodes have moved less than a third of the skin since the
    lists were built passes over the nodes with candidates only.
    Returns (pairs, stored penalty energy
    ½ Σ k (g − g0)² [J/m], deepest penetration g of a pair [m], deepest effective one g − g0
    [m], exposed edges, the largest ω² of a pair for the physical masses [1/s²])."""
    for t in range(book[B_NT]):
        fsc[touched[t], 0] = 0.0
        fsc[touched[t], 1] = 0.0
    book[B_NT] = 0
    if book[B_NE] < 0 or book[B_DIRTY] != 0:
        ne = exposed_edges(owner, across, bond, alive, calive, ex)
        nn = _collect_nodes(edges, ex, ne, mark, nodes)
        # a node that was in a pair but is no longer exposed leaves it
        for t in range(book[B_NPD]):
            if mark[paired[t]] == 0:
                _leave(paired[t], pair, g0, ge)
        for a in range(nn):
            mark[nodes[a]] = 0
        book[B_NE] = ne
        book[B_NN] = nn
        book[B_DIRTY] = 0
        book[B_VALID] = 0
    ne = book[B_NE]
    nn = book[B_NN]
    if ne == 0 or dt_ref <= 0.0:
        for t in range(book[B_NPD]):
            _leave(paired[t], pair, g0, ge)
        book[B_NPD] = 0
        book[B_VALID] = 0
        return 0, 0.0, 0.0, 0.0, ne, 0.0
    # the lists hold while no exposed node has moved a third of the skin: a pair valid now has
    # the node within gmax of its edge's segment p − ½t … q + ½t, whose ends move at most twice
    # as far as the nodes (1.5 dp − 0.5 dq), so node and box have moved apart by < skin
    if book[B_VALID] != 0:
        lim = (skin / 3.0) ** 2
        for a in range(nn):
            i = nodes[a]
            dx = x[i, 0] - xref[i, 0]
            dy = x[i, 1] - xref[i, 1]
            if dx * dx + dy * dy > lim:
                book[B_VALID] = 0
                break
    lst = vlist
    if book[B_VALID] == 0:
        nact, total, lst = _build_lists(x, edges, owner, quads, ptr, inc, ex, ne, nodes, nn,
                                        gmax + skin, cell, act, vptr, vlist)
        book[B_NACT] = nact
        book[B_VALID] = 1 if total <= vlist.shape[0] else 0
        book[B_BUILDS] += 1
        for a in range(nn):
            i = nodes[a]
            xref[i, 0] = x[i, 0]
            xref[i, 1] = x[i, 1]
            mark[i] = 1
        for a in range(nact):           # a node without candidates has no pair until the next build
            mark[act[a]] = 0
        for a in range(nn):
            if mark[nodes[a]] != 0:
                mark[nodes[a]] = 0
                _leave(nodes[a], pair, g0, ge)
        # the edges on some list (their geometry is needed each step), ascending
        used = np.zeros(ne, np.uint8)
        for r in range(total):
            used[lst[r]] = 1
        nref = 0
        for j in range(ne):
            if used[j] != 0:
                refd[nref] = j
                nref += 1
        book[B_NREF] = nref
    nact = book[B_NACT]
    # the listed edges' geometry once per step, one row per edge (the search reads nothing
    # else for the candidates it rejects): t = x_q − x_p, |t|², outward unit normal, x_p
    geo = np.empty((ne, 7))
    for r in range(book[B_NREF]):
        j = refd[r]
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
    # each listed node's pair (a node reads shared data and writes only its own state and
    # result row: in parallel where there are many), then the forces in node order, serially
    # (thread-independent sums)
    res = np.empty((nact, 4))
    best_k = np.empty(nact, np.int64)
    if nact >= PARALLEL_MIN:
        for a in prange(nact):
            _pair_row(a, x, act, edges, owner, quads, ex, geo, lst, vptr, gmax, pair, g0, ge,
                      best_k, res)
    else:
        for a in range(nact):
            _pair_row(a, x, act, edges, owner, quads, ex, geo, lst, vptr, gmax, pair, g0, ge,
                      best_k, res)
    pairs = 0
    stored = 0.0
    deepest = 0.0
    deepest_eff = 0.0
    w2 = 0.0
    npd = 0
    nt = 0
    for a in range(nact):
        best = best_k[a]
        if best < 0:
            continue
        i = act[a]
        paired[npd] = i
        npd += 1
        bg, bxi, bnx, bny = res[a, 0], res[a, 1], res[a, 2], res[a, 3]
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
    book[B_NT] = nt
    book[B_NPD] = npd
    return pairs, stored, deepest, deepest_eff, ne, w2
