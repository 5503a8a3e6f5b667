"""Forces of the zero-thickness 2D cohesive elements (4 nodes: a_m, b_m, a_f, b_f).

Kinematics (co-rotational): the mid-plane runs from the mid-point of the pair a to that of
pair b; t its unit tangent, n = (t_y, −t_x) its unit normal (from the matrix into the fibre,
as ``cohesive_mesh.CohesiveMesh.cohesive_normal`` at set-up). The separation of pair p is
Δ_p = x_pf − x_pm, with normal part δn = Δ·n (> 0 opening) and shear δs = Δ·t.

Integration: two points at the node pairs (Newton–Cotes/Lobatto, weight ℓ/2 each with ℓ the
current mid-plane length) — nodal integration avoids the traction oscillations of Gauss
points on stiff penalty interfaces. The law is the shared ``materials.cohesive.cohesive_update``
(bilinear mixed mode, Camanho–Dávila / BK), called once per point per step (it updates the
damage state).

Forces follow the quad's sign convention: ``fc`` is the internal force (acceleration =
(f_ext − Σ f_int)/m): +T·w on the fibre node, −T·w on the matrix node, T = tn·n + ts·t.
A cohesive element with alive ≤ 0 (failed by connectivity, or fully damaged and removed by
the solver) gives no force. Units SI per unit thickness. Race-free: per-element forces in a
prange over elements; sum them per node with ``quad.gather_add_nodal_forces`` and the
incidence ``quad.node_element_incidence(cohesive_nodes, n)``.
"""

from __future__ import annotations

import math

from numba import njit, prange

from cfrpcut.materials.cohesive import cohesive_stored_energy, cohesive_update


@njit(cache=True)
def _point_update(dn, ds, state, props, tr):
    # a plain call, so the prange loop's parfor pass does not see the inlined law
    return cohesive_update(dn, ds, 0.0, state, props, tr)


@njit(cache=True)
def _point_energy(dn, ds, state, props):
    return cohesive_stored_energy(dn, ds, 0.0, state, props)


@njit(cache=True, inline="always")
def _frame(x, c0, c1, c2, c3):
    ax = 0.5 * (x[c0, 0] + x[c2, 0])
    ay = 0.5 * (x[c0, 1] + x[c2, 1])
    bx = 0.5 * (x[c1, 0] + x[c3, 0])
    by = 0.5 * (x[c1, 1] + x[c3, 1])
    tx = bx - ax
    ty = by - ay
    ell = math.sqrt(tx * tx + ty * ty)
    tx /= ell
    ty /= ell
    return tx, ty, ty, -tx, ell


@njit(cache=True, parallel=True)
def cohesive_forces(x, cnodes, state, props, alive, fc, traction, dw):
    """Internal forces fc (k, 4, 2) [N/m] of the cohesive elements, their state updated.

    x (n, 2) current positions [m]; cnodes (k, 4) = (a_m, b_m, a_f, b_f); state (k, 2, 3)
    per point [d, max δm, dissipated J/m²] in/out; props ``materials.props.cohesive_props``;
    alive (k,). Out: traction (k, 2, 3) [tn, ts, 0] per point [Pa]; dw (k,) energy
    dissipated by this update [J/m].
    """
    k = cnodes.shape[0]
    for c in prange(k):
        for s in range(4):
            fc[c, s, 0] = 0.0
            fc[c, s, 1] = 0.0
        dw[c] = 0.0
        if alive[c] <= 0.0:
            for p in range(2):
                traction[c, p, 0] = 0.0
                traction[c, p, 1] = 0.0
                traction[c, p, 2] = 0.0
            continue
        am, bm, af, bf = cnodes[c, 0], cnodes[c, 1], cnodes[c, 2], cnodes[c, 3]
        tx, ty, nx, ny, ell = _frame(x, am, bm, af, bf)
        w = 0.5 * ell
        for p in range(2):
            im = am if p == 0 else bm
            jf = af if p == 0 else bf
            dx = x[jf, 0] - x[im, 0]
            dy = x[jf, 1] - x[im, 1]
            dn = dx * nx + dy * ny
            ds = dx * tx + dy * ty
            dwp = _point_update(dn, ds, state[c, p], props, traction[c, p])
            dw[c] += w * dwp
            Tx = traction[c, p, 0] * nx + traction[c, p, 1] * tx
            Ty = traction[c, p, 0] * ny + traction[c, p, 1] * ty
            # slots: 0 a_m, 1 b_m, 2 a_f, 3 b_f
            fc[c, p, 0] = -w * Tx
            fc[c, p, 1] = -w * Ty
            fc[c, 2 + p, 0] = w * Tx
            fc[c, 2 + p, 1] = w * Ty


@njit(cache=True, parallel=True)
def cohesive_energy(x, cnodes, state, props, alive, energy):
    """Recoverable energy energy (k,) [J/m] stored in each live cohesive element at x —
    what becomes eroded energy when the element is removed (failure by connectivity)."""
    for c in prange(cnodes.shape[0]):
        energy[c] = 0.0
        if alive[c] <= 0.0:
            continue
        am, bm, af, bf = cnodes[c, 0], cnodes[c, 1], cnodes[c, 2], cnodes[c, 3]
        tx, ty, nx, ny, ell = _frame(x, am, bm, af, bf)
        for p in range(2):
            im = am if p == 0 else bm
            jf = af if p == 0 else bf
            dx = x[jf, 0] - x[im, 0]
            dy = x[jf, 1] - x[im, 1]
            energy[c] += 0.5 * ell * _point_energy(dx * nx + dy * ny, dx * tx + dy * ty, state[c, p], props)
