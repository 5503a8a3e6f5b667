"""Zero-thickness cohesive elements: forces of fem/cohesive.py with the shared law (materials/cohesive.py)."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from numba import njit

from cfrpcut.fem import cohesive, cohesive_mesh, mesh as fm, quad
from cfrpcut.materials.props import cohesive_props

from test_fem_quad import LAM_M, MU_M, RHO_M, elastic_stress, grid

ELL = 1e-6
PROPS = cohesive_props(element_length_m=ELL)
K, N_STR, S_STR, GC = PROPS[0], PROPS[1], PROPS[2], PROPS[3]


def one_element(opening=(0.0, 0.0), angle_deg=0.0, shift=(0.0, 0.0)):
    """A single cohesive element along t = (cos a, sin a): matrix face a_m→b_m, fibre twins
    displaced by the opening (δn along n = (t_y, −t_x), δs along t)."""
    a = math.radians(angle_deg)
    t = np.array([math.cos(a), math.sin(a)])
    n = np.array([t[1], -t[0]])
    xm = np.array([[0.0, 0.0], ELL * t])
    d = opening[0] * n + opening[1] * t
    x = np.concatenate([xm, xm + d]) + np.asarray(shift)
    return x, np.array([[0, 1, 2, 3]], dtype=np.int64), t, n


def run_forces(x, cn, state=None, alive=None):
    k = cn.shape[0]
    state = np.zeros((k, 2, 3)) if state is None else state
    alive = np.ones(k) if alive is None else alive
    fc = np.empty((k, 4, 2))
    tr = np.empty((k, 2, 3))
    dw = np.empty(k)
    cohesive.cohesive_forces(x, cn, state, PROPS, alive, np.ones(k), fc, tr, dw, np.empty(k))
    return fc, tr, dw, state


# openings are ~1e-10 m differences of ~1e-6 m positions: roundoff ~1e-16·1e-6/1e-10 = 1e-12
# relative in the opening, so 1e-9 is the tolerance for anything computed from positions
RT = 1e-9


def test_elastic_opening_normal_and_shear():
    dn = 0.3 * N_STR / K                     # below initiation in pure mode I
    x, cn, t, n = one_element((dn, 0.0), angle_deg=25.0)
    fc, tr, dw, _ = run_forces(x, cn)
    assert tr[0, :, 0] == pytest.approx([K * dn] * 2, rel=RT)
    # internal force on each fibre node = +K δn (ℓ/2) n, matrix nodes the opposite, plus the
    # weight term ∓¼ K δn² t on the nodes of pair a / b (∂ψ/∂x with ψ = ℓ/2 Σ_p ½ K δn²); sums to 0
    assert np.allclose(fc[0, 2], K * dn * 0.5 * ELL * n - 0.25 * K * dn**2 * t, rtol=RT, atol=0)
    assert np.allclose(fc[0, 0], -K * dn * 0.5 * ELL * n - 0.25 * K * dn**2 * t, rtol=RT, atol=0)
    assert np.allclose(fc[0, 3], K * dn * 0.5 * ELL * n + 0.25 * K * dn**2 * t, rtol=RT, atol=0)
    assert np.allclose(fc[0].sum(axis=0), 0.0, atol=1e-12 * K * dn * ELL)
    assert dw[0] == 0.0
    ds = 0.3 * S_STR / K
    x, cn, t, n = one_element((0.0, ds), angle_deg=-70.0)
    fc, tr, _, _ = run_forces(x, cn)
    assert tr[0, :, 1] == pytest.approx([K * ds] * 2, rel=RT)
    assert np.allclose(fc[0, 3], K * ds * 0.5 * ELL * t + 0.25 * K * ds**2 * t, rtol=RT, atol=0)
    # compression: penalty, no damage
    x, cn, t, n = one_element((-2.0 * N_STR / K, 0.0))
    fc, tr, _, st = run_forces(x, cn)
    assert tr[0, 0, 0] == pytest.approx(-2.0 * N_STR, rel=RT) and st[0, 0, 0] == 0.0


def test_rigid_motion_gives_no_force_and_an_open_element_rotates_objectively():
    x, cn, _, _ = one_element((0.0, 0.0), angle_deg=10.0, shift=(3e-6, -1e-6))
    fc, _, _, _ = run_forces(x, cn)
    assert np.all(fc == 0.0)
    dn = 0.2 * N_STR / K
    x0, cn, _, _ = one_element((dn, 0.3 * dn))
    f0, _, _, _ = run_forces(x0, cn)
    a = math.radians(40.0)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    f1, _, _, _ = run_forces(x0 @ R.T + 5e-6, cn)
    assert np.allclose(f1[0], f0[0] @ R.T, rtol=0, atol=RT * np.abs(f0).max())


def _damaged_in_compression_and_shear(angle_deg=30.0, slip=0.3):
    """A cohesive element at d = 0.99999 (max opening far above the current one, so the state
    does not change), closed against the penalty, its faces slid by `slip` ℓ: tn = Kδn,
    ts = 1e-5 Kδs, T ∦ Δ, the regime of debonded faces sliding under compression."""
    dn, ds = -0.4 * N_STR / K, slip * ELL
    x, cn, _, _ = one_element((dn, ds), angle_deg=angle_deg, shift=(2e-6, 1e-6))
    x[3] += np.array([0.3, -0.2]) * 0.1 * ds         # the two pairs open differently
    state = np.zeros((1, 2, 3))
    state[0, :, 0] = 0.99999  # above d(δm) of this opening (0.9999865 at slip 3): frozen
    state[0, :, 1] = 10.0 * ELL
    return x, cn, state


def _difference_quotients(fn, x, h):
    """(8, …) central differences of fn over the element's 8 nodal coordinates (node-major)."""
    rows = []
    for a in range(4):
        for i in range(2):
            xp, xm = x.copy(), x.copy()
            xp[a, i] += h
            xm[a, i] -= h
            rows.append((np.asarray(fn(xp)) - np.asarray(fn(xm))) / (2 * h))
    return np.array(rows)


def _stored(x, cn, state):
    """ψ = Σ_p (ℓ/2) φ_p at the frozen state (J/m), what erosion would book."""
    e = np.empty(1)
    cohesive.cohesive_energy(x, cn, state.copy(), PROPS, np.ones(1), e)
    return e[0]


@pytest.mark.parametrize("slip", [0.3, 3.0])
def test_forces_of_a_damaged_element_are_the_gradient_of_its_energy(slip):
    # central differences of ψ with steps 1e-4 of the normal closure: truncation ~(h/ℓ)² ~ 1e-15,
    # round-off ~1e-16·ψ/h ~ 1e-9 of the forces; 1e-7 of the largest force bounds both
    x, cn, state = _damaged_in_compression_and_shear(slip=slip)
    fc, tr, _, st = run_forces(x, cn, state.copy())
    assert np.all(st[0, :, 0] == 0.99999)                    # the state did not change
    h = 1e-4 * abs(0.4 * N_STR / K)
    g = _difference_quotients(lambda y: _stored(y, cn, state), x, h).reshape(4, 2)
    scale = np.abs(fc[0]).max()
    assert np.abs(fc[0] - g).max() < 1e-7 * scale
    # without the frame and weight terms (the pair forces ±T·w only) the forces miss ∂ψ/∂x
    # by a large fraction in this regime: the terms matter
    w = 0.5 * np.linalg.norm(0.5 * (x[1] + x[3]) - 0.5 * (x[0] + x[2]))
    a, b = 0.5 * (x[0] + x[2]), 0.5 * (x[1] + x[3])
    t = (b - a) / np.linalg.norm(b - a)
    n = np.array([t[1], -t[0]])
    pair = np.zeros((4, 2))
    for p in range(2):
        T = tr[0, p, 0] * n + tr[0, p, 1] * t
        pair[p], pair[2 + p] = -w * T, w * T
    assert np.abs(pair - g).max() > 0.05 * scale


def test_a_damaged_element_conserves_angular_momentum_and_a_rigid_rotation_does_no_work():
    x, cn, state = _damaged_in_compression_and_shear(angle_deg=-55.0)
    fc, _, _, _ = run_forces(x, cn, state.copy())
    f = fc[0]
    # Σ f = 0 and Σ (x − c) × f = 0 to round-off (forces ~K δ ℓ, lever arms ~1e-6 m: 1e-12
    # relative): no net force, no net torque, so a rigid rotation ω about any point c, whose
    # power is ω Σ (x − c) × f, does no work
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * np.abs(f).max()
    c = np.array([-3e-6, 4e-6])
    power = float(np.sum((x[:, 0] - c[0]) * f[:, 1] - (x[:, 1] - c[1]) * f[:, 0]))
    assert abs(power) < 1e-12 * np.abs(f).max() * np.abs(x - c).max()


@pytest.mark.parametrize("seed", range(8))
def test_the_step_frequency_a_cohesive_element_reports_bounds_its_tangent_stiffness(seed):
    """Faces debonded (d = 0.99999, frozen), slid by up to 3 ℓ (the two points within 1 ℓ of
    each other), pressed closed, one pair more than the other, the matrix face stretched: the largest eigenvalue of the element's tangent
    stiffness (central differences of the forces) against the ω² the kernel reports for the
    solver's step, here with ω₀²/ℓ⁰ = 1, i.e. against λ_max = K ℓ (1 + ½ Σ_p k_p (δs_p/ℓ)²)
    (module docstring; for the lone element with nodal masses m the solver's ω₀² is Kℓ⁰/m).
    It must bound λ_max (1 % over: what the weight terms and the open point's residual
    stiffness may add, measured ≤ 0.4 %) and be tight (within 5 % below). At K alone the
    bound fails by up to 1 + slip²: the frame terms' rotational stiffness, unstable at a step
    set by K. h = 1e-3 of the closure: the forces are piecewise quadratic, round-off ~1e-9."""
    rng = np.random.default_rng(seed)
    pen = 0.2 * N_STR / K
    x, cn, t, n = one_element((-pen, 0.0), angle_deg=rng.uniform(-90.0, 90.0))
    slip_a = rng.uniform(-3.0, 3.0)
    x[2] += slip_a * ELL * t
    x[3] += (slip_a + rng.uniform(-1.0, 1.0)) * ELL * t - rng.uniform(0.0, 0.2) * pen * n
    x[0] -= rng.uniform(0.0, 0.3) * ELL * t                       # matrix face stretched
    x[1] += rng.uniform(0.0, 0.3) * ELL * t
    state = np.zeros((1, 2, 3))
    state[0, :, 0] = 0.99999                              # above d(δm) for δm ≲ 5 ℓ: frozen
    state[0, :, 1] = 10.0 * ELL
    k = 1
    fc, tr, w2 = np.empty((k, 4, 2)), np.empty((k, 2, 3)), np.empty(k)
    cohesive.cohesive_forces(x, cn, state.copy(), PROPS, np.ones(k), np.ones(k), fc, tr, np.empty(k), w2)
    assert np.all(tr[0, :, 0] < 0.0)                      # pressed closed (tilt ≤ 0.6 pen)
    k_el = _difference_quotients(lambda y: run_forces(y, cn, state.copy())[0][0].ravel(),
                                 x, 1e-3 * pen).T
    lam = np.linalg.eigvals(k_el).real.max()
    assert 0.95 * w2[0] * K <= lam <= 1.01 * w2[0] * K


def test_monotonic_opening_dissipates_gc_and_peaks_at_the_strength():
    x0, cn, _, n = one_element((0.0, 0.0), angle_deg=33.0)
    state = np.zeros((1, 2, 3))
    d0 = N_STR / K
    df = 2 * GC / N_STR
    total, peak = 0.0, 0.0
    for dn in np.linspace(0.0, 1.2 * df, 481):
        x = x0.copy()
        x[2:] += dn * n
        fc, tr, dw, state = run_forces(x, cn, state)
        total += dw[0]
        peak = max(peak, tr[0, 0, 0])
    # the law dissipates Gc per unit area exactly for a fixed mode (any step size), and the
    # element integrates it over its length ℓ: Gc·ℓ to roundoff. The traction never exceeds
    # N (roundoff), and the first sample past δ0 lies within one step Δ = 1.2 δf/480 of it on
    # the linear softening branch, where the traction falls by N Δ/(δf − δ0) per step of
    # opening: the peak sampled is N to that resolution (≈ 2.5e-3; δ0 < Δ, so the rising
    # branch, K per unit opening, resolves nothing)
    assert total == pytest.approx(GC * ELL, rel=1e-9)
    step = 1.2 * df / 480
    assert N_STR * (1.0 - step / (df - d0)) <= peak <= N_STR * (1.0 + 1e-12)
    assert np.all(state[0, :, 0] == 1.0)
    fc, tr, _, _ = run_forces(x, cn, state)
    assert np.all(fc == 0.0)                        # fully separated: no traction


def test_connectivity_failure_removes_the_force():
    dn = 0.2 * N_STR / K
    x, cn, _, _ = one_element((dn, 0.0))
    fc, _, _, _ = run_forces(x, cn, alive=np.zeros(1))
    assert np.all(fc == 0.0)
    e = np.empty(1)
    cohesive.cohesive_energy(x, cn, np.zeros((1, 2, 3)), PROPS, np.ones(1), e)
    assert e[0] == pytest.approx(0.5 * K * dn**2 * ELL, rel=RT)   # what erosion books


def _bonded_bar(w=4, hb=5):
    """Two blocks (matrix below y = 0, 'fibre' above) bonded by cohesive elements along y = 0."""
    X, q, _ = grid(w, 2 * hb, 1.0)
    X[:, 1] -= hb
    cen = X[q].mean(axis=1)
    phase = np.where(cen[:, 1] > 0, fm.FIBRE, fm.MATRIX).astype(np.int8)
    info = dict(theta_deg=0.0, offset_um=0.0, fibre_thickness_um=1e3, period_um=2e3, seed_um=1.0,
                y_top_um=float(hb), y_bottom_um=-float(hb), interfaces=[np.array([[0, 0], [w, 0.0]])])
    return cohesive_mesh.split_interfaces(fm.QuadMesh(X, q, phase, info))


@njit(cache=True)
def _pull(X, quads, b0, gamma0, k_hg, c_hgv, alive, area0, ptr, ie, ic, cn, cptr, cie, cic, props,
          mass, top, bot, V, t_ramp, dt, n_steps, lam, mu):
    """Explicit pull of the bonded bar: bottom fixed, top at velocity V (smooth start over
    t_ramp), every node on rollers in x (uniaxial strain: pure mode I)."""
    n, m, k = X.shape[0], quads.shape[0], cn.shape[0]
    x = X.copy()
    v = np.zeros_like(X)
    F = np.empty((m, 2, 2))
    s = np.empty((m, 6))
    fe = np.empty((m, 4, 2))
    e_hg = np.empty(m)
    p_hgv = np.empty(m)
    cstate = np.zeros((k, 2, 3))
    w2_0 = np.ones(k)
    w2 = np.empty(k)
    calive = np.ones(k)
    fc = np.empty((k, 4, 2))
    tr = np.empty((k, 2, 3))
    dwc = np.empty(k)
    f = np.empty_like(X)
    w_ext = 0.0
    dissipated = 0.0
    r_peak = 0.0
    for step in range(n_steps):
        tk = (step + 1) * dt
        quad.deformation_gradient(x, quads, b0, F)
        elastic_stress(F, lam, mu, s)
        quad.element_forces(x, v, quads, s, gamma0, k_hg, c_hgv, alive, fe, e_hg, p_hgv)
        quad.gather_nodal_forces(fe, ptr, ie, ic, f)
        cohesive.cohesive_forces(x, cn, cstate, props, calive, w2_0, fc, tr, dwc, w2)
        quad.gather_add_nodal_forces(fc, cptr, cie, cic, f)
        for c in range(k):
            dissipated += dwc[c]
        vt = V * min(tk / t_ramp, 1.0)
        r = 0.0
        for i in top:
            r += f[i, 1] + mass[i] * (vt - v[i, 1]) / dt     # reaction incl. the driven mass
        for i in range(n):
            v[i, 1] -= dt * f[i, 1] / mass[i]
            v[i, 0] = 0.0
        for i in top:
            v[i, 1] = vt
        for i in bot:
            v[i, 1] = 0.0
        w_ext += r * dt * vt
        if r > r_peak:
            r_peak = r
        for i in range(n):
            x[i, 0] += dt * v[i, 0]
            x[i, 1] += dt * v[i, 1]
    # energies at the end (on-step velocity ~ the half-step one; the bar is quasi-static)
    quad.deformation_gradient(x, quads, b0, F)
    elastic_stress(F, lam, mu, s)
    quad.element_forces(x, v, quads, s, gamma0, k_hg, c_hgv, alive, fe, e_hg, p_hgv)
    se = 0.0
    for e in range(m):
        se += 0.5 * (s[e, 0] * (F[e, 0, 0] - 1) + s[e, 1] * (F[e, 1, 1] - 1)
                     + s[e, 3] * (F[e, 0, 1] + F[e, 1, 0])) * area0[e] + e_hg[e]
    ke = 0.0
    for i in range(n):
        ke += 0.5 * mass[i] * (v[i, 0] ** 2 + v[i, 1] ** 2)
    return w_ext, dissipated, r_peak, ke, se, cstate


def test_bonded_bar_pulled_apart_peak_stress_and_fracture_energy_from_the_structure():
    cm = _bonded_bar()
    X = cm.nodes_um * 1e-6
    m = cm.quads.shape[0]
    model = quad.QuadModel(X, cm.quads, np.full(m, MU_M), kappa_stiffness=0.1)
    mass = quad.lumped_mass(model.area0, np.full(m, RHO_M), model.quads, len(X))
    cptr, cie, cic = quad.node_element_incidence(cm.cohesive_nodes, len(X))
    y = cm.nodes_um[:, 1]
    top, bot = np.flatnonzero(y == y.max()), np.flatnonzero(y == y.min())
    width = (cm.nodes_um[:, 0].max() - cm.nodes_um[:, 0].min()) * 1e-6
    # nodal stability with the penalty: a twin pair against each other, ω² = 2 K (ℓ/2) / m_node
    w_node = 2 * K * 0.5 * ELL / mass.min()
    L = np.empty(m)
    quad.characteristic_length(X, model.quads, L)
    c = math.sqrt((LAM_M + 2 * MU_M) / RHO_M)
    dt = 0.5 * min(2.0 / math.sqrt(w_node), L.min() / c)
    V = 0.2                                   # m/s: the interface opens δf in ~3 µs
    df = 2 * GC / N_STR
    t_end = 1.5 * df / V
    n_steps = int(t_end / dt)
    w_ext, diss, r_peak, ke, se, cstate = _pull(
        X, model.quads, model.b0, model.gamma0, model.k_hg, model.c_hgv, model.alive, model.area0, model.ptr,
        model.inc_elem, model.inc_corner, cm.cohesive_nodes, cptr, cie, cic, PROPS, mass, top, bot,
        V, 0.1 * t_end, dt, n_steps, LAM_M, MU_M)
    assert np.all(cstate[:, :, 0] == 1.0)                      # fully separated
    # peak stress carried by the bar = the normal strength: the bar is quasi-static (the
    # top block's inertial stress ρ H a is < 1e-3 N after the smooth start) and every point
    # opens alike (uniaxial strain); 2 % covers the stress waves of the drop at initiation
    assert r_peak / width == pytest.approx(N_STR, rel=0.02)
    # fracture energy from the structure: what the loading did minus what is left in the
    # blocks (kinetic, strain and hourglass energy of their ringing) equals Gc per unit width.
    # 5 %: the rectangle-rule work sum is first order in dt over the ~3 µs separation; the
    # law's own booking (diss) must agree too, closing the loop between forces and dissipation.
    print(f"G_struct/Gc = {(w_ext - ke - se) / width / GC:.4f}, peak/N = {r_peak / width / N_STR:.4f}")
    g_struct = (w_ext - ke - se) / width
    assert g_struct == pytest.approx(GC, rel=0.05)
    assert diss / width == pytest.approx(GC, rel=1e-6)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 threads")
def test_cohesive_forces_bit_identical_for_one_and_two_threads():
    m = fm.micro_zone_mesh(45.0, 40.0, 12.0, 1.0, 0.3)
    cm = cohesive_mesh.split_interfaces(m)
    rng = np.random.default_rng(2)
    x = cm.nodes_um * 1e-6 + 2e-10 * rng.standard_normal(cm.nodes_um.shape)
    out = []
    for nt in (1, 2):
        numba.set_num_threads(nt)
        fc, tr, dw, st = run_forces(x, cm.cohesive_nodes)
        ptr, ie, ic = quad.node_element_incidence(cm.cohesive_nodes, len(x))
        f = np.zeros_like(x)
        quad.gather_add_nodal_forces(fc, ptr, ie, ic, f)
        out.append((f, tr, dw, st))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for a, b in zip(*out):
        assert np.array_equal(a, b)


def test_erosion_removes_the_element_at_that_step_books_its_energy_and_fails_its_cohesives():
    from cfrpcut.fem import erosion
    m = fm.micro_zone_mesh(90.0, 30.0, 6.0, 1.0, 0.3)
    cm = cohesive_mesh.split_interfaces(m)
    X = cm.nodes_um * 1e-6
    ne = cm.quads.shape[0]
    model = quad.QuadModel(X, cm.quads, np.full(ne, MU_M), kappa_stiffness=0.1)
    # a fibre element touching an interface reaches its criterion at this step
    target = int(cm.cohesive_bulk[5, 1])
    failed = np.zeros(ne, dtype=np.bool_)
    failed[target] = True
    w_el = np.linspace(1.0, 2.0, ne)                    # stress work per element (J/m)
    wp_el = 0.25 * w_el                                 # its plastic + damage part
    e_hg = np.full(ne, 1e-3)
    stress = np.ones((ne, 6))
    count, e_el, e_h = erosion.erode(failed, model.alive, stress, w_el, wp_el, e_hg)
    assert count == 1 and model.alive[target] == 0.0 and model.alive.sum() == ne - 1
    assert e_el == pytest.approx(0.75 * w_el[target], rel=1e-12) and e_h == 1e-3
    assert np.all(stress[target] == 0.0) and np.all(np.delete(stress, target, axis=0) == 1.0)
    # deleted: no force from it even under a stress, and its cohesive neighbours fail
    s = np.zeros((ne, 6))
    s[:, 0] = 1e8
    model.internal_force(X, np.zeros_like(X), s)
    assert np.all(model.fe[target] == 0.0) and np.any(model.fe[target - 1] != 0.0)
    calive = np.ones(cm.n_cohesive)
    cohesive_mesh.fail_by_connectivity(model.alive, cm.cohesive_bulk, calive)
    assert np.array_equal(calive == 0.0, np.any(cm.cohesive_bulk == target, axis=1))
    # a second call deletes nothing more (the flag stays, the element is already gone)
    assert erosion.erode(failed, model.alive, stress, w_el, wp_el, e_hg) == (0, 0.0, 0.0)
    # nodes: only those whose every element is gone leave; here a corner element of the mesh
    corner = int(np.argmin(X[cm.quads].mean(axis=1)[:, 0] + X[cm.quads].mean(axis=1)[:, 1]))
    was = np.empty(len(X), dtype=np.bool_)
    erosion.live_nodes(model.ptr, model.inc_elem, model.alive, was)
    assert was.all()
    failed[:] = False
    failed[corner] = True
    erosion.erode(failed, model.alive, stress, w_el, wp_el, e_hg)
    now = np.empty(len(X), dtype=np.bool_)
    erosion.live_nodes(model.ptr, model.inc_elem, model.alive, now)
    lost = np.flatnonzero(was & ~now)
    counts = np.bincount(cm.quads.ravel(), minlength=len(X))
    assert len(lost) >= 1 and np.all(counts[lost] == 1) and np.all(np.isin(lost, cm.quads[corner]))
    mass = np.ones(len(X))
    v = np.ones_like(X)
    frozen = np.zeros(len(X), np.uint8)
    count, ke = erosion.freeze_lost_nodes(was, now, mass, v, frozen)
    assert count == len(lost) and ke == pytest.approx(len(lost) * 1.0)
    assert np.array_equal(np.flatnonzero(frozen), lost)


@njit(cache=True)
def svk_stress(F, lam, mu, s):
    """Saint Venant–Kirchhoff (objective under the arms' rotations): Cauchy σ = F S Fᵀ / J."""
    for e in range(F.shape[0]):
        a, b, c, d = F[e, 0, 0], F[e, 0, 1], F[e, 1, 0], F[e, 1, 1]
        exx = 0.5 * (a * a + c * c - 1.0)
        eyy = 0.5 * (b * b + d * d - 1.0)
        exy = 0.5 * (a * b + c * d)
        tr = exx + eyy
        sxx = lam * tr + 2 * mu * exx
        syy = lam * tr + 2 * mu * eyy
        sxy = 2 * mu * exy
        J = a * d - b * c
        # σ = F S Fᵀ / J
        t00 = a * sxx + b * sxy
        t01 = a * sxy + b * syy
        t10 = c * sxx + d * sxy
        t11 = c * sxy + d * syy
        s[e, 0] = (t00 * a + t01 * b) / J
        s[e, 1] = (t10 * c + t11 * d) / J
        s[e, 2] = lam * tr / J
        s[e, 3] = (t00 * c + t01 * d) / J
        s[e, 4] = 0.0
        s[e, 5] = 0.0


@njit(cache=True)
def _dcb(X, quads, b0, gamma0, k_hg, c_hgv, alive, ptr, ie, ic, cn, cptr, cie, cic, props, mass,
         n_up, n_dn, ends, V, t_ramp, dt, n_steps, lam, mu, every):
    """Opening of a DCB at its arm ends (pins, x fixed), opening rate V after a smooth start."""
    n, m, k = X.shape[0], quads.shape[0], cn.shape[0]
    x = X.copy()
    v = np.zeros_like(X)
    F = np.empty((m, 2, 2))
    s = np.empty((m, 6))
    fe = np.empty((m, 4, 2))
    e_hg = np.empty(m)
    p_hgv = np.empty(m)
    cstate = np.zeros((k, 2, 3))
    w2_0 = np.ones(k)
    w2 = np.empty(k)
    calive = np.ones(k)
    fc = np.empty((k, 4, 2))
    tr = np.empty((k, 2, 3))
    dwc = np.empty(k)
    f = np.empty_like(X)
    out = np.zeros((n_steps // every + 1, 5))
    j = 0
    for step in range(n_steps):
        tk = (step + 1) * dt
        quad.deformation_gradient(x, quads, b0, F)
        svk_stress(F, lam, mu, s)
        quad.element_forces(x, v, quads, s, gamma0, k_hg, c_hgv, alive, fe, e_hg, p_hgv)
        quad.gather_nodal_forces(fe, ptr, ie, ic, f)
        cohesive.cohesive_forces(x, cn, cstate, props, calive, w2_0, fc, tr, dwc, w2)
        quad.gather_add_nodal_forces(fc, cptr, cie, cic, f)
        vt = 0.5 * V * min(tk / t_ramp, 1.0)
        # reaction at the upper pin: internal force + the pin's own inertia (v before the update)
        P = f[n_up, 1] + mass[n_up] * (vt - v[n_up, 1]) / dt
        for i in range(n):
            v[i, 0] = (v[i, 0] - dt * f[i, 0] / mass[i]) * (1.0 - 1e-3)
            v[i, 1] = (v[i, 1] - dt * f[i, 1] / mass[i]) * (1.0 - 1e-3)
        v[n_up, 1] = vt
        v[n_dn, 1] = -vt
        v[n_up, 0] = 0.0
        v[n_dn, 0] = 0.0
        for i in range(n):
            x[i, 0] += dt * v[i, 0]
            x[i, 1] += dt * v[i, 1]
        if step % every == 0:
            out[j, 0] = P
            out[j, 1] = (x[n_up, 1] - X[n_up, 1]) - (x[n_dn, 1] - X[n_dn, 1])
            # crack tip: the largest x of a fully damaged cohesive point
            tip = 0.0
            for c in range(k):
                for p in range(2):
                    if cstate[c, p, 0] >= 1.0:
                        xp = X[cn[c, p], 0]
                        if xp > tip:
                            tip = xp
            out[j, 2] = tip
            # end-section rotations of the two arms: (u_x(top) − u_x(bottom)) / thickness
            for r in range(2):
                it, ib = ends[r, 0], ends[r, 1]
                out[j, 3 + r] = ((x[it, 0] - X[it, 0]) - (x[ib, 0] - X[ib, 0])) / (X[it, 1] - X[ib, 1])
            j += 1
    return out[:j]


def test_dcb_fracture_energy_from_the_structure_matches_gc():
    # DCB with elastic arms (E = 100 GPa, ν = 0.3, Saint Venant–Kirchhoff: objective under the
    # arms' rotation), each arm 5 µm thick, 60 µm long, pre-crack 12 µm, 1 µm elements, the
    # shared cohesive law on the bonded part. Fracture energy from the structure: the J-integral
    # of a DCB loaded by opposite forces P at the arm ends is J = P (θ_up − θ_dn) per unit
    # width, θ the rotations of the loaded end sections (path independent, exact for beam-like
    # arms at the load line, whatever the cohesive zone: Paris et al. 1987, Sørensen et al.),
    # and J = Gc while the crack propagates with a fully developed cohesive zone. Also the
    # compliance method: C = δ/P gives an effective crack length (root rotation included)
    # a = (3E'I C/2)^(1/3), and G = P² a²/(E'I).
    E, nu, rho = 100e9, 0.3, 1780.0
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    h_arm, L, a0 = 5, 60, 12
    X, q, _ = grid(L, 2 * h_arm, 1.0)
    X[:, 1] -= h_arm
    cen = X[q].mean(axis=1)
    phase = np.where(cen[:, 1] > 0, fm.FIBRE, fm.MATRIX).astype(np.int8)
    info = dict(theta_deg=0.0, offset_um=0.0, fibre_thickness_um=1e3, period_um=2e3, seed_um=1.0,
                y_top_um=float(h_arm), y_bottom_um=-float(h_arm), interfaces=[np.array([[0, 0], [L, 0.0]])])
    cm = cohesive_mesh.split_interfaces(fm.QuadMesh(X, q, phase, info))
    m_nodes0 = len(X)                       # twins (the upper arm's y = 0 nodes) come after
    mid = cm.nodes_um[cm.cohesive_nodes[:, :2]].mean(axis=1)[:, 0]
    bonded = mid > a0
    cn = np.ascontiguousarray(cm.cohesive_nodes[bonded])
    Xm = cm.nodes_um * 1e-6
    m = cm.quads.shape[0]
    model = quad.QuadModel(Xm, cm.quads, np.full(m, mu), kappa_stiffness=0.1)
    mass = quad.lumped_mass(model.area0, np.full(m, rho), model.quads, len(Xm))
    cptr, cie, cic = quad.node_element_incidence(cn, len(Xm))
    x_um = cm.nodes_um
    n_up = int(np.flatnonzero((x_um[:, 0] == 0) & (x_um[:, 1] == 0.5 * h_arm + 0.5 * (h_arm % 2)))[0]) \
        if h_arm % 2 else int(np.flatnonzero((x_um[:, 0] == 0) & (x_um[:, 1] == h_arm // 2 + 0.0))[0])
    n_dn = int(np.flatnonzero((x_um[:, 0] == 0) & (x_um[:, 1] == -x_um[n_up, 1]))[0])
    at0 = np.flatnonzero(x_um[:, 0] == 0)
    up_top = int(at0[x_um[at0, 1] == h_arm][0])
    dn_bot = int(at0[x_um[at0, 1] == -h_arm][0])
    zero = at0[x_um[at0, 1] == 0]
    up_bot = int(zero[zero >= m_nodes0][0]) if np.any(zero >= m_nodes0) else int(zero[0])
    dn_top = int(zero[zero < m_nodes0][0])
    ends = np.array([[up_top, up_bot], [dn_top, dn_bot]], dtype=np.int64)
    c = math.sqrt((lam + 2 * mu) / rho)
    Lc = np.empty(m)
    quad.characteristic_length(Xm, model.quads, Lc)
    dt = 0.5 * min(Lc.min() / c, 2.0 / math.sqrt(2 * PROPS[0] * 0.5e-6 / mass.min()))
    Ep = E / (1 - nu**2)
    h = h_arm * 1e-6
    EI = Ep * h**3 / 12
    a_end = 30e-6
    P_end = math.sqrt(GC * EI) / a_end
    delta_end = 2 * P_end * a_end**3 / (3 * EI)
    T1 = 2 * math.pi / (3.516 * math.sqrt(EI / (rho * h)) / a_end**2)
    t_total = 20 * T1                        # slow: the opening takes 20 arm periods at a = 30 µm
    V = delta_end / t_total
    n_steps = int(t_total / dt)
    hist = _dcb(Xm, model.quads, model.b0, model.gamma0, model.k_hg, model.c_hgv, model.alive,
                model.ptr, model.inc_elem, model.inc_corner, cn, cptr, cie, cic, PROPS, mass,
                n_up, n_dn, ends, V, 0.05 * t_total, dt, n_steps, lam, mu, 50)
    P, d, tip, th_up, th_dn = hist.T
    J = P * np.abs(th_up - th_dn)
    sel = (tip > (a0 + 3) * 1e-6) & (tip < (L - 12) * 1e-6)
    assert sel.sum() > 20, "the crack must have propagated over the measuring window"
    a_eff = np.cbrt(1.5 * EI * d[sel] / P[sel])
    g_cm = np.mean(P[sel] ** 2 * a_eff**2 / EI)
    print(f"DCB: J/Gc = {J[sel].mean() / GC:.4f} ± {J[sel].std() / GC:.4f} over {sel.sum()} samples "
          f"(tip {tip[sel].min() * 1e6:.1f}-{tip[sel].max() * 1e6:.1f} um); compliance method {g_cm / GC:.2f} Gc")
    # 5 %: the end-rotation J is exact for beam-like arms; what remains is dynamics (20 arm
    # periods of loading, light damping) and the one-point arms' bending error (1-4 % softer at
    # 5 elements through the arm). The compliance method adds beam theory's neglect of shear
    # (E'h²/(4κGa²) ≈ 2 % at a = 20 µm).
    assert abs(J[sel].mean() / GC - 1.0) < 0.05
    assert abs(g_cm / GC - 1.0) < 0.05
