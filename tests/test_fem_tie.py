"""The EHM zone under the micro zone and the tie joining them (cfrpcut.fem.mesh, cfrpcut.fem.tie)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from cfrpcut.fem import mesh as fm, quad, quality, tie

from test_fem_quad import LAM_M, MU_M, RHO_M, E_M, NU_M, elastic_stress


@pytest.mark.parametrize("theta", [0, 45, 135, 10])
def test_two_zone_mesh_grades_to_ten_microns_and_ties_every_bottom_node(theta):
    micro = fm.micro_zone_mesh(theta, 60.0, 20.0, 1.0, 0.3)
    tz = fm.two_zone_mesh(micro, 60.0)
    m = tz.mesh
    ehm = slice(tz.n_micro_elements, None)
    assert np.all(m.phase[ehm] == fm.EHM)
    assert np.all(quality.signed_areas(m.nodes_um, m.quads) > 0)
    edges = quality.edge_lengths(m.nodes_um, m.quads[ehm])
    assert edges.max() > 7.0 and edges.max() < 14.0          # coarsens toward ~10 µm
    assert quality.element_angles_deg(m.nodes_um, m.quads[ehm]).min() >= 20.0
    assert quality.aspect_ratio(m.nodes_um, m.quads[ehm]).max() <= 5.0
    # every micro-zone bottom node is a slave, lying on its master edge
    assert np.array_equal(np.sort(tz.tie.slaves), np.sort(micro.node_set("bottom")))
    p = m.nodes_um[tz.tie.slaves]
    q = (tz.tie.weights[:, :1] * m.nodes_um[tz.tie.masters[:, 0]]
         + tz.tie.weights[:, 1:] * m.nodes_um[tz.tie.masters[:, 1]])
    assert np.allclose(p, q, atol=1e-9)
    assert np.all(tz.tie.masters >= tz.n_micro_nodes)


# 80, 88, 89.9, 90.1, 92: the sides lean by 2.8, 0.56, 0.03, 0.03, 0.56 µm over the 16 µm
# depth. A lean below one EHM element (2 µm) left an end triangle gmsh could not mesh (a short
# edge of one segment, "1D mesh cannot be divided by 2") until such sides were straightened;
# 80° keeps its tied end triangles.
@pytest.mark.parametrize("theta", [0, 10, 30, 45, 80, 88, 89.9, 90, 90.1, 92, 135, 150, 170])
def test_workpiece_is_a_rectangle_with_the_micro_zone_tied_inside(theta):
    micro = fm.micro_zone_mesh(theta, 50.0, 16.0, 1.0, 0.3)
    wp = fm.workpiece_mesh(micro, 30.0)
    m = wp.mesh
    x0, x1, yb, yt = m.info["box_um"]
    area = quality.signed_areas(m.nodes_um, m.quads)
    # the two zones tile the rectangle exactly (1e-9: summation roundoff), no inversion
    assert area.min() > 0 and area.sum() == pytest.approx((x1 - x0) * (yt - yb), rel=1e-9)
    assert quality.flat_top(m) and yt == 0.0
    assert np.all(m.nodes_um[:, 0] >= x0) and np.all(m.nodes_um[:, 0] <= x1)
    ehm = slice(wp.n_micro_elements, None)
    inclined = 30 <= theta <= 150 and 16.0 / abs(np.tan(np.radians(theta))) >= 2.0  # by 2 seeds
    # the EHM triangle at an inclined end has the angle 90° − θ at its tip; one element takes
    # it, and with it an aspect of about 1 / sin(tip) (5.8 at 10°)
    tip = abs(90.0 - theta) if inclined else 90.0
    assert quality.element_angles_deg(m.nodes_um, m.quads[ehm]).min() >= min(20.0, tip) - 1e-9
    assert quality.aspect_ratio(m.nodes_um, m.quads[ehm]).max() <= max(5.0, 1.0 / math.sin(math.radians(tip)))
    t = wp.tie
    p = m.nodes_um[t.slaves]
    q = t.weights[:, :1] * m.nodes_um[t.masters[:, 0]] + t.weights[:, 1:] * m.nodes_um[t.masters[:, 1]]
    assert np.allclose(p, q, atol=1e-9)
    # nested: every master node sits on a slave node
    mn = np.unique(t.masters)
    d = np.min(np.linalg.norm(m.nodes_um[mn][:, None, :] - p[None, :, :], axis=2), axis=1)
    assert d.max() < 1e-9
    # slaves: the micro bottom, plus each inclined side
    bottom = micro.node_set("bottom")
    assert np.isin(bottom, t.slaves).all()
    assert (len(t.slaves) > len(bottom)) == inclined
    assert ("straightened_sides" in m.info) == (30 <= theta <= 150 and not inclined and theta != 90)
    # the micro zone keeps its elements (none inverted above) and its phases
    assert np.array_equal(m.phase[:wp.n_micro_elements], micro.phase)


@pytest.mark.parametrize("theta, scaled", [(85.0, True), (45.0, False), (90.0, False)])
def test_ehm_density_brings_the_end_triangle_tips_to_the_micro_zone_step(theta, scaled):
    """The quickstart scene at seed 2: at 85° the end triangles' 5° tips hold EHM elements
    whose step is several times below the micro zone's; the model raises their density until
    each step is the micro zone's smallest (to roundoff) and changes nothing else; at 45° and
    90° every density is the phase's."""
    from cfrpcut.config import load_case
    from cfrpcut.fem.method import build_model
    case = load_case("configs/quickstart.yaml", ["method.kind=fem", "method.seed_um=2",
                                                 f"workpiece.fibre_orientation_deg={theta}"])
    model = build_model(case)
    d = model.state.method
    ph, q = d["phase"], d["quads"]
    mat = case.materials
    rho_phase = np.array([mat.matrix.density_kg_per_m3, mat.fibre.density_kg_per_m3,
                          mat.ehm.density_kg_per_m3])[ph]
    c_phase = d["c_el"] * np.sqrt(d["rho0"] / rho_phase)   # c ∝ ρ^(-1/2)
    L = np.empty(len(q))
    quad.characteristic_length(model.mesh.nodes_um * 1e-6, q, L)
    micro_min = (L / c_phase)[ph != fm.EHM].min()
    assert ((L / c_phase)[ph == fm.EHM].min() < 0.5 * micro_min) == scaled
    raised = d["rho0"] > rho_phase
    assert np.all(ph[raised] == fm.EHM) and np.all((L / c_phase)[raised] < micro_min)
    assert (L / d["c_el"]).min() == pytest.approx(micro_min, rel=1e-12)
    assert (model.ehm_mass_added_fraction > 0) == scaled


def test_tie_interpolates_affine_fields_and_conserves_force_and_mass():
    micro = fm.micro_zone_mesh(45, 40.0, 10.0, 1.0, 0.3)
    tz = fm.two_zone_mesh(micro, 30.0)
    X = tz.mesh.nodes_um
    t = tz.tie
    A = np.array([[0.3, -0.2], [0.1, 0.05]])
    field = X @ A.T + 0.7
    vals = field.copy()
    vals[t.slaves] = 0.0
    tie.tie_interpolate(vals, t.slaves, t.masters, t.weights)
    assert np.allclose(vals, field, rtol=0, atol=1e-12)
    rng = np.random.default_rng(1)
    f = rng.standard_normal(X.shape)
    before = f.sum(axis=0)
    tie.tie_gather(f, t.slaves, t.m_ptr, t.m_nodes, t.m_entry_slave, t.m_entry_weight)
    assert np.allclose(f.sum(axis=0), before, rtol=1e-12)       # momentum conserved
    assert np.all(f[t.slaves] == 0.0)


@njit(cache=True)
def _internal_forces(x, v, quads, b0, gamma0, k_hg, c_hgv, alive, ptr, inc_e, inc_c, lam, mu,
                     F, s, fe, e_hg, p_hgv, f_all):
    """Element internal forces (stress + stiffness hourglass) gathered per node, slaves
    included (before the tie moves them onto the masters)."""
    quad.deformation_gradient(x, quads, b0, F)
    elastic_stress(F, lam, mu, s)
    quad.element_forces(x, v, quads, s, gamma0, k_hg, c_hgv, alive, fe, e_hg, p_hgv)
    quad.gather_nodal_forces(fe, ptr, inc_e, inc_c, f_all)


@njit(cache=True)
def _tied_block_run(X, quads, b0, gamma0, k_hg, c_hgv, alive, area0, ptr, inc_e, inc_c, mass, free,
                    slaves, masters, weights, m_ptr, m_nodes, m_es, m_ew, top, bot, pin, u_top,
                    T_ramp, dt, n_steps, k_ramp_end, lam, mu, gather_weight_error):
    """Leapfrog (central differences): top pulled by u_top with a cos ramp over T_ramp (its y
    DOF driven), bottom on rollers (y driven), one bottom node pinned in x; light damping after
    the ramp. Returns the final x, v and, at the end of the (undamped) ramp: the external work,
    kinetic energy, internal work, strain energy and hourglass energy.

    Work accounting, exact for the leapfrog step (docs/fem.md "Tie"): with f_k the internal
    force at x_k and Δx_k = x_{k+1} − x_k,
      internal work  W_int = Σ_k ½ (f_k + f_{k+1})·Δx_k over *every* node, slaves included,
                     from the element forces before the tie gathers them;
      external work  W_ext = Σ_k ½ (f_k + f_{k+1})·Δx_k over the driven DOFs (the reaction
                     of a massless driver), from the gathered forces;
      kinetic energy KE_N  = Σ_free ½ m v_{N−½}·v_{N+½} (free DOFs).
    For the free DOFs m (v_{k+½} − v_{k−½}) = −dt f_k telescopes to KE_N = −Σ_free trapezoid,
    so W_ext = KE + W_int holds to round-off *if and only if* the gathered forces do the same
    work on the masters as the element forces on the slaves, i.e. the tie does no work.
    gather_weight_error: a relative error put on the gathering weights only (0 in the real
    test; ≠ 0 shows that the balance detects a tie that does work)."""
    n, m = X.shape[0], quads.shape[0]
    x = X.copy()
    v = np.zeros_like(X)
    F = np.empty((m, 2, 2))
    s = np.empty((m, 6))
    fe = np.empty((m, 4, 2))
    e_hg = np.empty(m)
    p_hgv = np.empty(m)
    f_all = np.zeros_like(X)
    f_all_new = np.zeros_like(X)
    f = np.zeros_like(X)
    f_new = np.zeros_like(X)
    dx = np.zeros_like(X)
    mew = m_ew * (1.0 + gather_weight_error)
    drive_y = np.zeros(n, np.bool_)
    drive_x = np.zeros(n, np.bool_)
    for i in top:
        drive_y[i] = True
    for i in bot:
        drive_y[i] = True
    drive_x[pin] = True
    _internal_forces(x, v, quads, b0, gamma0, k_hg, c_hgv, alive, ptr, inc_e, inc_c, lam, mu,
                     F, s, fe, e_hg, p_hgv, f_all)
    f[:, :] = f_all
    tie.tie_gather(f, slaves, m_ptr, m_nodes, m_es, mew)
    w_ext = 0.0
    w_int = 0.0
    w_ext_ramp = w_int_ramp = 0.0
    ke = se = ehg = 0.0
    for k in range(n_steps):
        tk = (k + 1) * dt
        for i in range(n):
            if free[i]:
                v[i, 0] -= dt * f[i, 0] / mass[i]
                v[i, 1] -= dt * f[i, 1] / mass[i]
        vy_top = 0.0
        if tk < T_ramp:
            vy_top = u_top * 0.5 * math.pi / T_ramp * math.sin(math.pi * tk / T_ramp)
        for i in top:
            v[i, 1] = vy_top
        for i in bot:
            v[i, 1] = 0.0
        v[pin, 0] = 0.0
        tie.tie_interpolate(v, slaves, masters, weights)
        for i in range(n):
            dx[i, 0] = dt * v[i, 0]
            dx[i, 1] = dt * v[i, 1]
            x[i, 0] += dx[i, 0]
            x[i, 1] += dx[i, 1]
        _internal_forces(x, v, quads, b0, gamma0, k_hg, c_hgv, alive, ptr, inc_e, inc_c, lam, mu,
                         F, s, fe, e_hg, p_hgv, f_all_new)
        f_new[:, :] = f_all_new
        tie.tie_gather(f_new, slaves, m_ptr, m_nodes, m_es, mew)
        for i in range(n):
            w_int += 0.5 * ((f_all[i, 0] + f_all_new[i, 0]) * dx[i, 0]
                            + (f_all[i, 1] + f_all_new[i, 1]) * dx[i, 1])
            if drive_x[i]:
                w_ext += 0.5 * (f[i, 0] + f_new[i, 0]) * dx[i, 0]
            if drive_y[i]:
                w_ext += 0.5 * (f[i, 1] + f_new[i, 1]) * dx[i, 1]
        f_all[:, :] = f_all_new
        f[:, :] = f_new
        if k == k_ramp_end:
            # undamped so far; KE_N = ½ m v_{N−½}·v_{N+½} on the free DOFs (v_{N+½} is the
            # next step's velocity before any prescription: the free update only)
            for i in range(n):
                if free[i]:
                    for c in range(2):
                        if (c == 0 and not drive_x[i]) or (c == 1 and not drive_y[i]):
                            vn = v[i, c] - dt * f[i, c] / mass[i]
                            ke += 0.5 * mass[i] * v[i, c] * vn
            for e in range(m):
                exx = F[e, 0, 0] - 1.0
                eyy = F[e, 1, 1] - 1.0
                gxy = F[e, 0, 1] + F[e, 1, 0]
                se += 0.5 * (s[e, 0] * exx + s[e, 1] * eyy + s[e, 3] * gxy) * area0[e]
                ehg += e_hg[e]
            w_ext_ramp = w_ext
            w_int_ramp = w_int
        if tk > T_ramp:               # damp only after the ramp, to settle the static state
            for i in range(n):
                v[i, 0] *= 1.0 - 0.01
                v[i, 1] *= 1.0 - 0.01
    return x, v, w_ext_ramp, ke, w_int_ramp, se, ehg


def _tied_block(kind):
    if kind == "below-90":
        micro = fm.micro_zone_mesh(90.0, 20.0, 10.0, 1.0, 0.3)
        tz = fm.two_zone_mesh(micro, 20.0, top_size_um=2.0, max_size_um=4.0)
    else:
        micro = fm.micro_zone_mesh(45.0, 16.0, 8.0, 1.0, 0.3)
        tz = fm.workpiece_mesh(micro, 12.0, top_size_um=2.0, max_size_um=4.0)
    return tz


def _run_tied_block(tz, gather_weight_error=0.0, ramps=4.0):
    msh = tz.mesh
    X = msh.nodes_m
    n, m = len(X), msh.n_elements
    model = quad.QuadModel(X, msh.quads, np.full(m, MU_M), kappa_stiffness=0.1)
    mass = quad.lumped_mass(model.area0, np.full(m, RHO_M), model.quads, n)[:, None].copy()
    t = tz.tie
    tie.tie_gather(mass, t.slaves, t.m_ptr, t.m_nodes, t.m_entry_slave, t.m_entry_weight)
    free = mass[:, 0] > 0
    y = msh.nodes_um[:, 1]
    top = np.abs(y - 0.0) < 1e-9
    bot = np.abs(y - msh.info["y_bottom_um"]) < 1e-9
    pin = np.flatnonzero(bot)[np.argmin(msh.nodes_um[bot, 0])]
    H = -msh.info["y_bottom_um"] * 1e-6
    eps = 1e-4
    c = math.sqrt((LAM_M + 2 * MU_M) / RHO_M)
    L = np.empty(m)
    quad.characteristic_length(X, model.quads, L)
    dt = 0.5 * L.min() / c
    T_ramp = 10 * H / c                                   # 10 wave transits: quasi-static
    n_steps = int(ramps * T_ramp / dt)
    k_ramp_end = int(T_ramp / dt)
    top_i, bot_i = np.flatnonzero(top), np.flatnonzero(bot)
    x, v, w_ext, ke, w_int, se, ehg = _tied_block_run(
        X, model.quads, model.b0, model.gamma0, model.k_hg, model.c_hgv, model.alive, model.area0,
        model.ptr, model.inc_elem, model.inc_corner, mass[:, 0].copy(), free,
        t.slaves, t.masters, t.weights, t.m_ptr, t.m_nodes, t.m_entry_slave, t.m_entry_weight,
        top_i, bot_i, pin, eps * H, T_ramp, dt, n_steps, k_ramp_end, LAM_M, MU_M,
        gather_weight_error)
    return model, x, eps, dict(w_ext=w_ext, ke=ke, w_int=w_int, se=se, ehg=ehg, dt=dt, T_ramp=T_ramp)


@pytest.mark.parametrize("kind", ["below-90", "workpiece-45"])
def test_tied_block_carries_uniform_stress_and_the_tie_does_no_work(kind):
    # one isotropic material (the matrix) in both zones: the exact solution of a block on
    # rollers pulled at its top is affine, σ_yy = E/(1 − ν²) ε_yy, σ_xx = 0 (plane strain),
    # and the tie reproduces affine fields exactly, so any error is the tie's (or the loop's).
    # "workpiece-45": a parallelogram micro zone in a rectangle of EHM, tied on three sides.
    tz = _tied_block(kind)
    t = tz.tie
    X = tz.mesh.nodes_m
    n = len(X)
    model, x, eps, b = _run_tied_block(tz)
    m = model.quads.shape[0]
    F = np.empty((m, 2, 2))
    s = np.empty((m, 6))
    quad.deformation_gradient(x, model.quads, model.b0, F)
    elastic_stress(F, LAM_M, MU_M, s)
    syy_exact = E_M / (1 - NU_M**2) * eps
    # 1 %: the static state is affine and exactly representable by the nested tie; what is left
    # is the residual of the damped relaxation (measured ~1e-3 after 3 ramp times). A non-nested
    # master face (slave forces transferred inconsistently) fails this by ~5 %.
    assert np.max(np.abs(s[:, 1] / syy_exact - 1.0)) < 0.01
    assert np.max(np.abs(s[:, 0])) < 0.01 * syy_exact
    # the tie moves slaves exactly with the interpolated master motion, so it does no work:
    # the virtual power Σ_s f_s·v_s − Σ_m (Σ w f_s)·v_m vanishes identically
    rng = np.random.default_rng(3)
    fs = rng.standard_normal(X.shape)
    vv = rng.standard_normal(X.shape)
    tie.tie_interpolate(vv, t.slaves, t.masters, t.weights)
    p_slaves = float(np.sum(fs[t.slaves] * vv[t.slaves]))
    g = fs.copy()
    g[~np.isin(np.arange(n), t.slaves)] = 0.0
    tie.tie_gather(g, t.slaves, t.m_ptr, t.m_nodes, t.m_entry_slave, t.m_entry_weight)
    p_masters = float(np.sum(g * vv))
    assert abs(p_slaves - p_masters) < 1e-12 * (abs(p_slaves) + 1.0)
    # the dynamic run's energy balance with the leapfrog-exact work sums (_tied_block_run):
    # W_ext = KE + W_int to round-off when the tie does no work. 1e-6 of the external work is
    # the bound; round-off of ~1e5 steps of sums is ~1e-12 relative (measured below).
    res = abs(b["w_ext"] - b["ke"] - b["w_int"]) / b["w_ext"]
    # the internal work is stored as strain + hourglass energy: the small-strain potential
    # differs from the work of the current-geometry forces by O(ε) = 1e-4 (geometric terms),
    # and the trapezoid path integral by O((dt/T_ramp)²) ~ 1e-6
    stored = abs(b["w_int"] - b["se"] - b["ehg"]) / b["w_int"]
    print(f"{kind}: tie energy residual / external work = {res:.2e}; "
          f"(W_int − strain − hourglass) / W_int = {stored:.2e}; "
          f"KE / W_ext = {b['ke'] / b['w_ext']:.2e}; dt/T_ramp = {b['dt'] / b['T_ramp']:.2e}")
    assert b["w_ext"] > 0 and res < 1e-6
    assert stored < 1e-3


def test_energy_balance_detects_a_tie_that_does_work():
    # the same balance with the gathering weights 1 % off the interpolation weights (forces
    # moved to the masters no longer match the slaves' motion): the residual must show it,
    # so the 1e-6 bound above is a real test of the tie
    tz = _tied_block("below-90")
    _, _, _, b = _run_tied_block(tz, gather_weight_error=0.01, ramps=1.05)
    res = abs(b["w_ext"] - b["ke"] - b["w_int"]) / b["w_ext"]
    print(f"1 % gathering error: residual / external work = {res:.2e}")
    assert res > 1e-4
