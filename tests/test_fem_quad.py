"""Verification of the one-point Q4 with Flanagan–Belytschko hourglass control (cfrpcut.fem.quad).

The stress law here is a plain isotropic linear-elastic plane-strain law on the small strain
ε = sym(F) − I, written in this file only: it verifies the element, not the materials.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from numba import njit

from cfrpcut.fem import quad
from cfrpcut.materials import data

E_M = data.MATRIX["E_GPa"] * 1e9
NU_M = data.MATRIX["nu"]
RHO_M = data.MATRIX_DENSITY_KG_PER_M3
LAM_M = E_M * NU_M / ((1 + NU_M) * (1 - 2 * NU_M))
MU_M = E_M / (2 * (1 + NU_M))
M_M = LAM_M + 2 * MU_M          # P-wave (uniaxial-strain) modulus E(1−ν)/((1+ν)(1−2ν))


@njit(cache=True)
def elastic_stress(F, lam, mu, stress):
    """σ = λ tr ε I + 2μ ε, ε = sym(F) − I (plane strain, small strain)."""
    for e in range(F.shape[0]):
        exx = F[e, 0, 0] - 1.0
        eyy = F[e, 1, 1] - 1.0
        exy = 0.5 * (F[e, 0, 1] + F[e, 1, 0])
        tr = exx + eyy
        stress[e, 0] = lam * tr + 2 * mu * exx
        stress[e, 1] = lam * tr + 2 * mu * eyy
        stress[e, 2] = lam * tr
        stress[e, 3] = 2 * mu * exy      # Voigt [11, 22, 33, 12, 23, 13] (materials/voigt.py)
        stress[e, 4] = 0.0
        stress[e, 5] = 0.0


def grid(nx, ny, h, distort=0.0, seed=0, shear=0.0):
    """(nodes (n,2), quads (m,4) CCW): nx×ny cells of size h, interior nodes jittered by distort·h."""
    i, j = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="xy")
    X = np.stack([i.ravel() * h + shear * j.ravel() * h, j.ravel() * h], axis=1).astype(float)
    rng = np.random.default_rng(seed)
    interior = (i.ravel() > 0) & (i.ravel() < nx) & (j.ravel() > 0) & (j.ravel() < ny)
    X[interior] += distort * h * rng.uniform(-1, 1, size=(interior.sum(), 2))
    nid = lambda a, b: b * (nx + 1) + a  # noqa: E731
    q = [[nid(a, b), nid(a + 1, b), nid(a + 1, b + 1), nid(a, b + 1)] for b in range(ny) for a in range(nx)]
    return X, np.array(q, dtype=np.int64), interior


def forces(model, x, v):
    m = model.quads.shape[0]
    F = np.empty((m, 2, 2))
    quad.deformation_gradient(x, model.quads, model.b0, F)
    s = np.empty((m, 6))
    elastic_stress(F, LAM_M, MU_M, s)
    return model.internal_force(x, v, s)


def test_mean_derivatives_reproduce_linear_fields():
    X, q, _ = grid(3, 3, 1e-6, distort=0.3, seed=1)
    b = np.empty((q.shape[0], 4, 2))
    a = np.empty(q.shape[0])
    quad.element_geometry(X, q, b, a)
    for e in range(q.shape[0]):
        xe = X[q[e]]
        # Σ_a x_ai b_aj = δ_ij and Σ_a b_a = 0 (exact for the bilinear quad; roundoff only)
        assert np.allclose(xe.T @ b[e], np.eye(2), atol=1e-12)
        # b ~ 1/h ~ 1e6 1/m: the sum of four such terms is zero to ~1e-16 · 1e6 · a few
        assert np.allclose(b[e].sum(axis=0), 0.0, atol=1e-9 * np.abs(b[e]).max())
        shoelace = 0.5 * sum(xe[k, 0] * xe[(k + 1) % 4, 1] - xe[(k + 1) % 4, 0] * xe[k, 1] for k in range(4))
        assert a[e] == pytest.approx(shoelace, rel=1e-12)


def test_force_patch_test_static_with_hourglass_control():
    h = 1e-6
    X, q, interior = grid(6, 5, h, distort=0.25, seed=3)
    model = quad.QuadModel(X, q, shear_modulus=np.full(q.shape[0], MU_M), kappa_stiffness=0.1,
                           density=RHO_M, wave_speed=math.sqrt(M_M / RHO_M), kappa_viscous=0.1)
    G = np.array([[2e-3, -1e-3], [5e-4, -1.5e-3]])        # displacement gradient
    W = np.array([[1e3, -4e2], [2e2, 3e2]])               # velocity gradient [1/s]
    x = X + X @ G.T + np.array([3e-8, -2e-8])
    v = X @ W.T + np.array([1.0, 2.0])
    f = forces(model, x, v)
    sig = np.max(np.abs(LAM_M * np.trace(0.5 * (G + G.T)) + 2 * MU_M * 0.5 * (G + G.T)))
    typical = sig * h                                      # nodal force of a stressed element
    # 1e-10: constant stress cancels at interior nodes and γ⁰ annihilates linear fields, so
    # only roundoff (~1e-16 relative per term, a few tens of terms) remains.
    assert np.max(np.abs(f[interior])) < 1e-10 * typical
    assert np.max(np.abs(f[~interior])) > 0.1 * typical   # the boundary does carry the stress
    assert np.max(model.e_hg) < 1e-20 * sig * h * h        # no hourglass energy for a linear field
    assert np.max(model.p_hgv) < 1e-20 * sig * h * h * 1e3


def test_force_patch_test_dynamic_interior_stays_on_field():
    # boundary nodes driven along x = X + t·W·X; interior nodes start with v = W·X and must stay
    # on the field under explicit central differences, hourglass control on.
    h = 1e-6
    X, q, interior = grid(6, 6, h, distort=0.25, seed=7)
    c = math.sqrt(M_M / RHO_M)
    model = quad.QuadModel(X, q, np.full(q.shape[0], MU_M), kappa_stiffness=0.1,
                           density=RHO_M, wave_speed=c, kappa_viscous=0.1)
    mass = quad.lumped_mass(model.area0, np.full(q.shape[0], RHO_M), model.quads, X.shape[0])
    L = np.empty(q.shape[0])
    quad.characteristic_length(X, model.quads, L)
    dt = 0.5 * L.min() / c
    W = np.array([[2e4, 1e4], [-5e3, 1.5e4]])             # 300 steps → strains ~1e-3
    x = X.copy()
    v = X @ W.T
    for step in range(300):
        f = forces(model, x, v)
        a = -f / mass[:, None]
        v[interior] += dt * a[interior]
        x = x + dt * v
        t = (step + 1) * dt
        x[~interior] = X[~interior] + t * (X[~interior] @ W.T)
    t = 300 * dt
    exact = X + t * (X @ W.T)
    # relative to the displacement scale; 1e-9: roundoff accumulated over 300 steps
    disp = np.max(np.abs(exact - X))
    assert np.max(np.abs(x[interior] - exact[interior])) < 1e-9 * disp


def square(h=1e-6):
    X = np.array([[0, 0], [h, 0], [h, h], [0, h]], dtype=float)
    return X, np.array([[0, 1, 2, 3]], dtype=np.int64)


def test_hourglass_mode_resisted_with_closed_form_energy():
    h = 1e-6
    X, q = square(h)
    kappa = 0.1
    model = quad.QuadModel(X, q, np.array([MU_M]), kappa_stiffness=kappa)
    delta = 1e-9
    hvec = np.array(quad.HOURGLASS_BASE)
    for direction in (0, 1):
        u = np.zeros_like(X)
        u[:, direction] = delta * hvec
        f = forces(model, X + u, np.zeros_like(X))
        # one-point stress sees no strain in the hourglass mode; the whole force is hourglass
        # and restoring: f_int ∥ u, f·u = 2 E_hg (quadratic potential)
        e_exact = 0.5 * (kappa * MU_M / 4.0) * (4 * delta) ** 2   # ½ k q², k = κG/4 (square), q = 4δ
        assert model.e_hg[0] == pytest.approx(e_exact, rel=1e-9)
        assert float(np.sum(f * u)) == pytest.approx(2 * e_exact, rel=1e-6)
        cosang = np.sum(f * u) / (np.linalg.norm(f) * np.linalg.norm(u))
        assert cosang == pytest.approx(1.0, abs=1e-9)
    # κ_s = 1 for λ = 0 equals the full-integration energy of the mode: ½∫ (2μ ε_xx² + μ γ_xy²)
    # with u_x = δ ξη = 4δ x y / h² on a centred square → (2/3)(3μ)δ² = 2μδ².
    full = quad.QuadModel(X, q, np.array([MU_M]), kappa_stiffness=1.0)
    u = np.zeros_like(X)
    u[:, 0] = delta * hvec
    forces(full, X + u, np.zeros_like(X))
    assert full.e_hg[0] == pytest.approx(2 * MU_M * delta**2, rel=1e-9)


def test_rigid_motion_produces_no_force_and_hourglass_state_rotates():
    h = 1e-6
    X, q, _ = grid(2, 2, h, distort=0.2, seed=5)
    model = quad.QuadModel(X, q, np.full(4, MU_M), kappa_stiffness=0.1, density=RHO_M,
                           wave_speed=2000.0, kappa_viscous=0.1)
    ang = math.radians(30.0)
    R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    x = X @ R.T + np.array([5e-6, -2e-6])
    v = (x - x.mean(0)) @ np.array([[0, -1e4], [1e4, 0]]).T + np.array([3.0, 1.0])   # rigid spin + drift
    m = q.shape[0]
    F = np.empty((m, 2, 2))
    quad.deformation_gradient(x, model.quads, model.b0, F)
    # a rigid rotation: the hourglass part is zero to roundoff (the stress law is small-strain,
    # so only the hourglass and viscous terms are checked for rigid motion)
    f = model.internal_force(x, v, np.zeros((m, 6)))
    scale = model.k_hg.max() * h
    assert np.max(np.abs(f)) < 1e-12 * scale * 1e3
    assert np.max(model.e_hg) < 1e-24 * model.k_hg.max() * h * h * 1e6
    assert np.max(model.p_hgv) < 1e-20 * model.c_hgv.max()
    # a hourglassed state, then rotated: same energy, force rotated with the body (objective)
    u = np.zeros_like(X)
    u[:, 0] = 1e-8 * np.sin(7e6 * X[:, 1]) * np.cos(5e6 * X[:, 0])
    f0 = model.internal_force(X + u, np.zeros_like(X), np.zeros((m, 6))).copy()
    e0 = model.e_hg.copy()
    f1 = model.internal_force((X + u) @ R.T, np.zeros_like(X), np.zeros((m, 6)))
    assert np.all(e0 > 0)
    assert np.allclose(model.e_hg, e0, rtol=1e-9)
    assert np.allclose(f1, f0 @ R.T, rtol=0, atol=1e-9 * np.abs(f0).max())


def test_viscous_hourglass_dissipates_only_hourglass_rates():
    X, q = square()
    model = quad.QuadModel(X, q, np.array([MU_M]), kappa_stiffness=0.0, density=RHO_M,
                           wave_speed=2000.0, kappa_viscous=0.1)
    v = np.zeros_like(X)
    v[:, 1] = 0.5 * np.array(quad.HOURGLASS_BASE)
    f = model.internal_force(X, v, np.zeros((1, 6)))
    # c_v |γ·v|², γ = h on a square, γ·v = 4·0.5 = 2; power = f·v
    assert model.p_hgv[0] == pytest.approx(model.c_hgv[0] * 4.0, rel=1e-12)
    assert float(np.sum(f * v)) == pytest.approx(model.p_hgv[0], rel=1e-12)


def test_deformation_gradient_exact_for_affine_map():
    X, q, _ = grid(3, 2, 1e-6, distort=0.3, seed=11)
    model = quad.QuadModel(X, q, np.full(q.shape[0], MU_M))
    Fx = np.array([[1.2, 0.3], [-0.1, 0.9]])
    F = np.empty((q.shape[0], 2, 2))
    quad.deformation_gradient(X @ Fx.T + 1e-6, model.quads, model.b0, F)
    assert np.allclose(F, Fx, atol=1e-12)


def test_time_step_estimate_is_below_lumped_mass_stability_limit():
    # dt_stable = 2/ω_max of the lumped-mass system; the estimate min(L)/c must not exceed it
    h = 1e-6
    for distort, shear in ((0.0, 0.0), (0.25, 0.0), (0.0, 1.0)):   # squares, jittered, 45° rhombi
        X, q, _ = grid(4, 4, h, distort=distort, seed=2, shear=shear)
        model = quad.QuadModel(X, q, np.full(q.shape[0], MU_M), kappa_stiffness=0.1)
        mass = quad.lumped_mass(model.area0, np.full(q.shape[0], RHO_M), model.quads, X.shape[0])
        n = X.size
        K = np.empty((n, n))
        eps = 1e-12
        for k in range(n):
            d = np.zeros(n)
            d[k] = eps
            fp = forces(model, X + d.reshape(-1, 2), np.zeros_like(X)).ravel()
            fm = forces(model, X - d.reshape(-1, 2), np.zeros_like(X)).ravel()
            K[:, k] = (fp - fm) / (2 * eps)
        minv = 1.0 / np.sqrt(np.repeat(mass, 2))
        w2 = np.linalg.eigvalsh(0.5 * (K + K.T) * np.outer(minv, minv)).max()
        dt_crit = 2.0 / math.sqrt(w2)
        L = np.empty(q.shape[0])
        quad.characteristic_length(X, model.quads, L)
        dt_est = L.min() / math.sqrt(M_M / RHO_M)
        assert dt_est <= dt_crit
        assert dt_est > 0.3 * dt_crit   # and not wastefully small


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 threads")
def test_forces_bit_identical_for_one_and_two_threads():
    X, q, _ = grid(60, 40, 1e-6, distort=0.2, seed=9)
    model = quad.QuadModel(X, q, np.full(q.shape[0], MU_M), kappa_stiffness=0.1, density=RHO_M,
                           wave_speed=2000.0, kappa_viscous=0.05)
    rng = np.random.default_rng(0)
    x = X + 1e-8 * rng.standard_normal(X.shape)
    v = rng.standard_normal(X.shape)
    out = []
    for nt in (1, 2):
        numba.set_num_threads(nt)
        out.append((forces(model, x, v).copy(), model.e_hg.copy(), model.p_hgv.copy()))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for a, b in zip(out[0], out[1]):
        assert np.array_equal(a, b)


def _pulse_speed(shear):
    """Speed of the energy centroid of a right-going pulse in a roller-sided bar (uniaxial strain).

    The pulse is set as the exact right-going d'Alembert state u_x = g(x − ct), v_x = −c g'(x)
    at every node, so the driven end's shape (slanted for parallelograms) plays no part; the
    top and bottom are horizontal and every node is on rollers in y (v_y = 0), so the
    continuum problem is exactly one-dimensional in x.
    """
    h = 1e-6
    nx, ny = 420, 3
    X, q, _ = grid(nx, ny, h, shear=shear)
    c = math.sqrt(M_M / RHO_M)
    m = q.shape[0]
    model = quad.QuadModel(X, q, np.full(m, MU_M), kappa_stiffness=0.1)
    mass = quad.lumped_mass(model.area0, np.full(m, RHO_M), model.quads, X.shape[0])
    L = np.empty(m)
    quad.characteristic_length(X, model.quads, L)
    dt = 0.9 * L.min() / c
    w = 60 * h                            # pulse 60 elements long
    x0 = 90 * h
    amp = 1e-10                           # strain ~ amp·π/w ~ 1e-5: linear regime
    xi = X[:, 0] - x0
    inside = np.abs(xi) < 0.5 * w
    g = np.where(inside, amp * np.cos(np.pi * xi / w) ** 2, 0.0)
    dg = np.where(inside, -amp * np.pi / w * np.sin(2 * np.pi * xi / w), 0.0)
    x = X.copy()
    x[:, 0] += g
    v = np.zeros_like(X)
    v[:, 0] = -c * dg
    v_half = v.copy()                     # central difference: v at t − dt/2 ≈ v(0)
    F = np.empty((m, 2, 2))
    s = np.empty((m, 6))
    f = np.empty_like(X)
    t1, t2 = 40 * h / c, 240 * h / c      # centroid travels 200 elements, far from both ends
    out = {}
    t = 0.0
    n_steps = int(t2 / dt) + 2
    for step in range(n_steps):
        quad.deformation_gradient(x, model.quads, model.b0, F)
        elastic_stress(F, LAM_M, MU_M, s)
        model.internal_force(x, v_half, s, out=f)
        v_new = v_half - dt * f / mass[:, None]
        v_new[:, 1] = 0.0
        v_node = 0.5 * (v_half + v_new)   # on-step velocity for the kinetic energy
        ke = mass * v_node[:, 0] ** 2
        out[step] = (t, float(np.sum(ke * X[:, 0]) / np.sum(ke)))
        v_half = v_new
        x += dt * v_half
        t += dt
    ts = np.array([out[k][0] for k in out])
    xs = np.array([out[k][1] for k in out])
    sel = (ts >= t1) & (ts <= t2)
    slope = np.polyfit(ts[sel], xs[sel], 1)[0]
    return slope, c


@pytest.mark.parametrize("shear", [0.0, 1.0])     # rectangles; 45° parallelograms
def test_longitudinal_pulse_speed_uniaxial_strain(shear):
    c_num, c = _pulse_speed(shear)
    # 2 %: the kinetic-energy centroid of a right-going pulse moves at the group velocity,
    # whose error is the mesh dispersion ∝ (h/w)² (lumped mass: c_g = c·cos(kh/2)); for a
    # 60-element cos² pulse that is ~0.1 % on squares, ~0.6 % on 45° parallelograms (whose
    # long diagonal is the effective spacing; halving w quadruples it, so a slip in b or in
    # the hourglass stiffness, or a wrong modulus (√(E/ρ) is 31 % off), fails the test).
    assert abs(c_num / c - 1.0) < 0.02


def _assembled_stiffness(model, lam, mu):
    """Small-strain stiffness of the one-point quad + stiffness hourglass:
    K_e = A Bᵀ D B + k (γ⊗γ)⊗I₂ (D plane strain on (ε_xx, ε_yy, γ_xy))."""
    n = model.X.shape[0]
    K = np.zeros((2 * n, 2 * n))
    D = np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])
    for e in range(model.quads.shape[0]):
        b = model.b0[e]
        B = np.zeros((3, 8))
        B[0, 0::2] = b[:, 0]
        B[1, 1::2] = b[:, 1]
        B[2, 0::2] = b[:, 1]
        B[2, 1::2] = b[:, 0]
        g = model.gamma0[e]
        Kh = np.zeros((8, 8))
        Kh[0::2, 0::2] = model.k_hg[e] * np.outer(g, g)
        Kh[1::2, 1::2] = model.k_hg[e] * np.outer(g, g)
        Ke = model.area0[e] * B.T @ D @ B + Kh
        dofs = np.ravel(np.stack([2 * model.quads[e], 2 * model.quads[e] + 1], axis=1))
        K[np.ix_(dofs, dofs)] += Ke
    return K


def test_cantilever_tip_deflection_matches_euler_bernoulli():
    # matrix, elastic, L/h = 20, 8 elements through the thickness; a static solve with the
    # element's own stiffness (checked against the explicit kernel first). Euler–Bernoulli in
    # plane strain: δ = P L³ / (3 E' I), E' = E/(1 − ν²), I = h³/12 (per unit width).
    h_el = 1e-6
    nx, ny = 160, 8
    X, q, _ = grid(nx, ny, h_el)
    m = q.shape[0]
    model = quad.QuadModel(X, q, np.full(m, MU_M), kappa_stiffness=0.1)
    K = _assembled_stiffness(model, LAM_M, MU_M)
    # the kernel's internal force is K·u to linearisation error (|u| ~ 1e-6 h: ~1e-6 relative)
    rng = np.random.default_rng(4)
    u = 1e-12 * rng.standard_normal(X.shape)
    f_kernel = forces(model, X + u, np.zeros_like(X)).ravel()
    f_lin = K @ u.ravel()
    assert np.max(np.abs(f_kernel - f_lin)) < 1e-5 * np.max(np.abs(f_lin))
    Lb, hb = nx * h_el, ny * h_el
    P = 1.0                                           # N/m of width, downward at the tip
    fext = np.zeros(X.size)
    tip = np.flatnonzero(np.abs(X[:, 0] - Lb) < 1e-12)
    wts = np.where((X[tip, 1] == 0) | (np.abs(X[tip, 1] - hb) < 1e-12), 0.5, 1.0)
    fext[2 * tip + 1] = -P * wts / wts.sum()
    clamped = np.flatnonzero(X[:, 0] < 1e-12)
    fixed = np.zeros(X.size, bool)
    fixed[2 * clamped] = fixed[2 * clamped + 1] = True
    fr = ~fixed
    uu = np.zeros(X.size)
    uu[fr] = np.linalg.solve(K[np.ix_(fr, fr)], fext[fr])
    mid_tip = tip[np.argmin(np.abs(X[tip, 1] - 0.5 * hb))]
    delta = -uu[2 * mid_tip + 1]
    Ep = E_M / (1 - NU_M**2)
    delta_eb = P * Lb**3 / (3 * Ep * hb**3 / 12)
    # 3 %: at L/h = 20 Timoshenko shear adds E'h²/(4κG L²) ≈ 0.25 %; 8 constant-strain layers
    # lose 1/n² ≈ 1.6 % of the bending stiffness, which the hourglass stiffness partly returns;
    # the clamp's restraint of the Poisson contraction is O(h/L).
    assert abs(delta / delta_eb - 1.0) < 0.03, delta / delta_eb
    # hourglass energy under 10 % of the internal energy
    uq = uu.reshape(-1, 2)
    e_hg = 0.5 * np.sum(model.k_hg * np.sum((model.gamma0[:, :, None] * uq[model.quads]).sum(axis=1) ** 2, axis=1))
    e_int = 0.5 * uu @ K @ uu
    assert e_hg < 0.10 * e_int
    print(f"cantilever: delta/delta_EB = {delta / delta_eb:.4f}, E_hg/E_int = {e_hg / e_int:.4f}")
