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

Frame and weight terms: the pair forces ±T·w alone are the gradient of the stored energy
ψ = Σ_p w φ_p(δn_p, δs_p) (w = ℓ/2, φ_p = ½ T·δ of the secant law) only while T ∥ Δ and ℓ is
fixed. A damaged point in compression (tn = Kδn, ts = (1−d)Kδs) has T ∦ Δ: the pairs exert a
net moment M = Σ_p w (ts δn − tn δs), and a rotating element does work — energy created or
destroyed with no change of state; sliding damaged faces (δs ~ ℓ) make it as large as the
pair forces. The rest of ∂ψ/∂x: the frame rotates with the mid-plane, dn = −t (n·d(b−a))/ℓ,
dt = n (n·d(b−a))/ℓ, and the weight stretches, dw = ½ t·d(b−a); so
dψ ∋ G·d(b−a), G = (M/ℓ) n + ½ (φ_a + φ_b) t, i.e. +½G on each node of pair b and −½G on
each node of pair a. With them the forces are ∂ψ/∂x at fixed damage: Σ f = 0, Σ x × f = 0
(angular momentum is conserved) and a rigid rotation does no work.

Stable step: the pair springs K w grow with the current length (w = ℓ/2) and the frame terms
carry a geometric stiffness. For a point pressed closed (tn = Kδn) with its faces slid by δs,
dδn = −δs dθ under a rotation dθ = n·d(b−a)/ℓ of the mid-plane, so the moment stiffens the
element's rotation mode. The largest eigenvalue of a lone element's tangent stiffness is
      λ_max = K ℓ (1 + ½ Σ_p k_p (δs_p/ℓ)²),  k_p = 1 closed, 1 − d_p open,
(to 0.4 %, checked against difference quotients over random slid configurations,
`test_fem_cohesive`), against the K ℓ⁰ that sets a twin-pair step at K alone. Mode II softens
over δf = 2 GIIc/S = 4 µm, four elements at 1 µm, so debonded faces slide by several ℓ under
pressure, and a step set by K alone is then unstable: at θ = 90° two such elements made
0.011 J/m of energy in two steps. The kernel returns ω² = (ω₀²/ℓ⁰) · ℓ · (1 + ½ Σ_p k_p
(δs_p/ℓ)²) per element for the solver's step, ω₀² the element's twin-pair frequency at K in
the reference configuration (`fem.method._cohesive_omega2`).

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
def cohesive_forces(x, cnodes, state, props, alive, omega2_0, fc, traction, dw, omega2):
    """Internal forces fc (k, 4, 2) [N/m] of the cohesive elements, their state updated.

    x (n, 2) current positions [m]; cnodes (k, 4) = (a_m, b_m, a_f, b_f); state (k, 2, 3)
    per point [d, max δm, dissipated J/m²] in/out; props ``materials.props.cohesive_props``;
    alive (k,); omega2_0 (k,) reference twin-pair ω₀²/ℓ⁰ [1/(s² m)]. Out: traction (k, 2, 3)
    [tn, ts, 0] per point [Pa]; dw (k,) energy dissipated by this update [J/m]; omega2 (k,)
    the element's twin-pair ω² [1/s²] in this configuration (module docstring; 0 if not alive).
    """
    k = cnodes.shape[0]
    for c in prange(k):
        for s in range(4):
            fc[c, s, 0] = 0.0
            fc[c, s, 1] = 0.0
        dw[c] = 0.0
        omega2[c] = 0.0
        if alive[c] <= 0.0:
            for p in range(2):
                traction[c, p, 0] = 0.0
                traction[c, p, 1] = 0.0
                traction[c, p, 2] = 0.0
            continue
        am, bm, af, bf = cnodes[c, 0], cnodes[c, 1], cnodes[c, 2], cnodes[c, 3]
        tx, ty, nx, ny, ell = _frame(x, am, bm, af, bf)
        w = 0.5 * ell
        moment = 0.0
        phi = 0.0
        geo = 0.0
        for p in range(2):
            im = am if p == 0 else bm
            jf = af if p == 0 else bf
            dx = x[jf, 0] - x[im, 0]
            dy = x[jf, 1] - x[im, 1]
            dn = dx * nx + dy * ny
            ds = dx * tx + dy * ty
            dwp = _point_update(dn, ds, state[c, p], props, traction[c, p])
            dw[c] += w * dwp
            tn = traction[c, p, 0]
            ts = traction[c, p, 1]
            moment += w * (ts * dn - tn * ds)
            geo += (1.0 if dn < 0.0 else 1.0 - state[c, p, 0]) * (ds / ell) * (ds / ell)
            phi += 0.5 * (tn * dn + ts * ds)       # φ_p of the secant law (= cohesive_stored_energy)
            Tx = tn * nx + ts * tx
            Ty = tn * ny + ts * ty
            # slots: 0 a_m, 1 b_m, 2 a_f, 3 b_f
            fc[c, p, 0] = -w * Tx
            fc[c, p, 1] = -w * Ty
            fc[c, 2 + p, 0] = w * Tx
            fc[c, 2 + p, 1] = w * Ty
        omega2[c] = omega2_0[c] * ell * (1.0 + 0.5 * geo)
        # frame and weight terms (module docstring): ±½ G on the b / a pairs' nodes
        gx = 0.5 * (moment * nx / ell + 0.5 * phi * tx)
        gy = 0.5 * (moment * ny / ell + 0.5 * phi * ty)
        fc[c, 0, 0] -= gx
        fc[c, 0, 1] -= gy
        fc[c, 2, 0] -= gx
        fc[c, 2, 1] -= gy
        fc[c, 1, 0] += gx
        fc[c, 1, 1] += gy
        fc[c, 3, 0] += gx
        fc[c, 3, 1] += gy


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
