"""Verification of the whole explicit FEM step (issue 6): the isotropic elastic cantilever
and, further down, the Hertz line contact under the tool's edge.

A matrix-only beam (plane strain, L/h = 20, 8 elements through the thickness, 2:1 elements
along the axis) clamped at its root (both DOFs of every root node fixed) is bent by a slow
prescribed tip displacement: every tip-section node moves in y along a cycloidal ramp
δ(t) = δ_max (t/T − sin(2πt/T)/2π) (zero velocity and acceleration at both ends), x free, so
the tip section carries a shear load and rotates freely — the cantilever under a tip load P.
The step is `fem.step.run_block` on the shared engine with the model arrays of
`fem.method.method_arrays` (the same builder `build_model` uses), hourglass stiffness and
bulk viscosity at the config defaults. Plasticity is off: the matrix yield stress is set to
1e5 MPa (the peak bending stress here is ~0.3 % of the real 74.7 MPa yield anyway) and the
test checks that no plastic strain appeared.

Closed form: Euler–Bernoulli, δ = P L³ / (3 E' I), E' = E/(1 − ν²) (plane strain), I = h³/12
per unit width; P = the measured tip reaction. Tolerances:
* 3 % (the issue's): the static solve with the same element (tests/test_fem_quad.py) gives
  1.013 × EB with squares — shear (Timoshenko: E'h²/(4κGL²) ≈ 0.3 % here) and root-clamp
  flexibility plus the one-point quad's missing in-element bending (≤ 1/8² of the bending
  energy) — so 3 % leaves room for the remaining ≤ 1 % dynamic error of the ramp (below);
* hourglass energy < 10 % of internal (the issue's): the in-element bending energy is at most
  1/8² ≈ 1.6 % of the total, the hourglass potential only a κ-fraction of it.

Time scale: the lowest mode with both ends held (clamped–pinned, λ² = 15.42) has period
T_cp ≈ 8 500 stable steps here (cfl 0.8), independent of a uniform mass scaling (which lengthens T_cp
and dt by the same √f) — so no mass scaling is used. The ramp lasts 3 T_cp: for a mode of period T the
inertial lag under the cycloid's acceleration is of order (T/T_r)²/(2π) ≈ 2 % during the
ramp and vanishes with the acceleration at its end (what remains is a free vibration of
that order at most); the measurement averages the tip
reaction over one more T_cp of hold at every step. The instantaneous tip reaction rings at
the element frequencies (measured swing ~1.5 × its mean during the hold, with a vibration
energy of only ~3e-4 of the stored one), so a sparse sample of it would alias: hence the
per-step average, and a second, independent estimate from the stored energy ½Kδ² (hold
mean of internal + hourglass energy less the mean kinetic energy). No damping besides the
method's own bulk viscosity at the case defaults (b1 = 0, b2 = 1.2: none for this smooth
motion). Measured with the defaults (cfl 0.8, κ = 0.1): δ/δ_EB = 1.010 (reaction), 1.011
(energy), hourglass/internal = 0.004; ~34 000 steps of 640 elements, ~20 s on one thread
of the shared machine once Numba's cache is warm (with cfl 0.5, κ = 0.05, b1 = 0.06: 1.014,
1.013, 0.002).
"""

import math
from types import SimpleNamespace

import numba
import numpy as np

from cfrpcut.config import validate_case
from cfrpcut.engine import layout as L
from cfrpcut.engine.driver import run
from cfrpcut.engine.state import EngineConfig, make_state
from cfrpcut.fem import step as S
from cfrpcut.fem.cohesive_mesh import split_interfaces
from cfrpcut.fem.mesh import EHM, FIBRE, MATRIX, QuadMesh
from cfrpcut.fem.method import method_arrays
from cfrpcut.fem.tie import build_tie
from cfrpcut.materials import props as P
from cfrpcut.materials.props import matrix_props, props_from_config
from cfrpcut.materials.voigt import principal_extremes
from cfrpcut.scene.tool import tool_geometry

L_UM, H_UM, NX, NY = 160.0, 8.0, 80, 8          # L/h = 20, 8 through the thickness, 2:1 quads


def _case():
    return validate_case({
        "version": 1, "name": "femverif", "dimension": 2,
        "cut": {"depth_um": 4.0, "length_um": 3.0},
        "workpiece": {"fibre_orientation_deg": 0.0},
        "method": {"kind": "fem", "seed_um": 1.0},
    })


def matrix_block_model(length_um, height_um, nx, ny, **kw):
    """Engine state of a matrix-only rectangular block [0, L] × [−H, 0] µm (nx × ny quads);
    the keywords are `matrix_grid_model`'s. Returns (state, props, node coordinates in m)."""
    return matrix_grid_model(np.linspace(0.0, length_um, nx + 1),
                             np.linspace(-height_um, 0.0, ny + 1), **kw)


def matrix_grid_model(xs_um, ys_um, *, yield_MPa=None, fixed=None, prescribed=None,
                      prescribed_v=None, v0=None, history_every=100, tool=None, engine=None):
    """Engine state of a matrix-only tensor-product grid of quads (node lines xs_um × ys_um,
    increasing) with the FEM step's data (`fem.method.method_arrays`: no cohesive elements, an
    empty tie), the case defaults for hourglass (stiffness, κ) and bulk viscosity.
    tool: (geom in m, reference point in m); default: a small tool parked 1 mm above the
    block. engine: EngineConfig fields over this model's (no mass scaling, a still tool).
    Returns (state, props, node coordinates in m)."""
    case = _case()
    xs, ys = np.asarray(xs_um, float), np.asarray(ys_um, float)
    nx, ny = xs.size - 1, ys.size - 1
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    n0 = (j * (nx + 1) + i).ravel()
    quads = np.stack([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1], axis=1).astype(np.int64)
    qm = QuadMesh(nodes, quads, np.full(quads.shape[0], MATRIX, np.int8), {})
    cm = split_interfaces(qm)                       # matrix only: no cohesive element
    tie = build_tie(cm.nodes_um, np.zeros(0, np.int64), np.zeros((0, 2), np.int64))
    mat = case.materials
    props = props_from_config(mat, case.damage.sph, mode="fem", fibre_angle_deg=0.0,
                              element_length_m=1e-6)
    if yield_MPa is not None:
        props["matrix"] = matrix_props(E_GPa=mat.matrix.E_GPa, nu=mat.matrix.nu,
                                       yield_MPa=yield_MPa, mode="fem",
                                       hardening=[(0.0, yield_MPa), (1.0, 1.1 * yield_MPa)])
    dens = {MATRIX: mat.matrix.density_kg_per_m3, FIBRE: mat.fibre.density_kg_per_m3,
            EHM: mat.ehm.density_kg_per_m3}
    shear = {MATRIX: float(props["matrix"][P.MAT_G]), FIBRE: mat.fibre.G12_GPa * 1e9,
             EHM: mat.ehm.G12_GPa * 1e9}
    hg, bv = case.method.hourglass, case.method.bulk_viscosity
    data, mass = method_arrays(cm, SimpleNamespace(tie=tie), props, dens, shear,
                               kappa_s=hg.coefficient if hg.type == "stiffness" else 0.0,
                               kappa_v=hg.coefficient if hg.type == "viscous" else 0.0,
                               bulk_q1=bv.linear, bulk_q2=bv.quadratic)
    x = cm.nodes_um * 1e-6
    cfg = dict(mass_scale=1.0, cutting_speed_m_per_s=1e-9, ramp_travel_m=0.0,
               safety=float(case.method.cfl), pen_limit_m=1.0, v_limit_m_per_s=1e4,
               history_every=history_every, health_every=1000)
    cfg.update(engine or {})
    geom, start = tool or (tool_geometry(2e-6, 5.0, 6.0, 20e-6, 20e-6), np.array([0.0, 1e-3]))
    st = make_state(x, mass, geom, start, EngineConfig(**cfg), offset=np.zeros(x.shape[0]),
                    v=v0, fixed=fixed, prescribed=prescribed, prescribed_v=prescribed_v,
                    method=data)
    return st, props, x


def test_explicit_elastic_cantilever_matches_euler_bernoulli():
    x_probe = np.stack(np.meshgrid(np.linspace(0, L_UM, NX + 1), np.linspace(-H_UM, 0, NY + 1),
                                   indexing="xy"), axis=-1).reshape(-1, 2) * 1e-6
    tol = 1e-3 * H_UM / NY * 1e-6
    root = np.abs(x_probe[:, 0]) < tol
    tip = np.abs(x_probe[:, 0] - L_UM * 1e-6) < tol
    fixed = np.column_stack([root, root])
    presc = np.column_stack([np.zeros_like(tip), tip])
    st, props, x = matrix_block_model(L_UM, H_UM, NX, NY, yield_MPa=1e5, fixed=fixed,
                                      prescribed=presc, prescribed_v=np.zeros_like(x_probe))
    assert np.allclose(x, x_probe)
    pm = props["matrix"]
    E, nu = float(pm[P.MAT_E]), float(pm[P.MAT_NU])
    Ep = E / (1.0 - nu * nu)
    Lm, hm = L_UM * 1e-6, H_UM * 1e-6
    I = hm ** 3 / 12.0
    rho = float(_case().materials.matrix.density_kg_per_m3)
    omega_cp = 15.418 / Lm ** 2 * math.sqrt(Ep * I / (rho * hm))
    T_cp = 2.0 * math.pi / omega_cp
    delta_max = 0.02 * hm                       # δ/L = 1e-3: geometrically linear
    old = numba.get_num_threads()
    numba.set_num_threads(1)                    # small mesh: fork-join would dominate
    try:
        run(st, S.run_block, n_steps=1, block_steps=1)
        dt = float(st.dt)
        steps_cp = T_cp / dt
        T = 3.0 * T_cp
        n_blocks = 150
        nb = max(1, int(round(T / dt / n_blocks)))
        t0 = st.time

        def cyc(t):
            s = min(max(t / T, 0.0), 1.0)
            return delta_max * (s - math.sin(2.0 * math.pi * s) / (2.0 * math.pi))

        # piecewise-constant velocity per block: the block's mean velocity, so that the tip
        # is on the cycloid at every block end (dt is constant here: the mesh barely moves)
        while st.time - t0 < T:
            ta = st.time - t0
            tb = ta + nb * dt
            st.bc_v[tip, 1] = (cyc(tb) - cyc(ta)) / (nb * dt)
            run(st, S.run_block, n_steps=nb, block_steps=nb)
        st.bc_v[tip, 1] = 0.0
        # hold one T_cp, the tip reaction sampled at every step: its time average is the static
        # load (the residual ringing of the tip nodes is high-frequency and averages out, while
        # a sparse sample of it would alias)
        n_hold = int(round(T_cp / dt))
        R = np.empty(n_hold)
        ke = np.empty(n_hold)
        u = np.empty(n_hold)
        for k in range(n_hold):
            run(st, S.run_block, n_steps=1, block_steps=1)
            R[k] = np.sum(st.rbc[tip, 1])
            ke[k] = 0.5 * np.sum(st.m[:, None] * st.v ** 2)
            u[k] = st.out[L.O_INTERNAL] + st.out[L.O_HOURGLASS]
    finally:
        numba.set_num_threads(old)
    h = st.history_dict()
    delta = float(np.mean(st.x[tip, 1] - x[tip, 1]))
    P_tip = float(np.mean(R))
    assert np.all(np.isfinite(st.x)) and P_tip > 0.0
    delta_eb = P_tip * Lm ** 3 / (3.0 * Ep * I)
    ratio = delta / delta_eb
    # second, independent estimate from the energy: the static stored energy ½ K δ² is the
    # hold-averaged elastic + hourglass energy less the vibration's share (≈ its mean KE)
    K = 2.0 * (np.mean(u) - np.mean(ke)) / delta ** 2
    ratio_energy = 3.0 * Ep * I / Lm ** 3 / K
    hg = h["hourglass_J"][-1] / h["internal_J"][-1]
    w_ext = h["external_bc_J"][-1]
    print(f"cantilever: {NX}x{NY} quads, {st.step} steps ({steps_cp:.0f} per T_cp), "
          f"delta/delta_EB = {ratio:.4f} (reaction), {ratio_energy:.4f} (energy); "
          f"hourglass/internal = {hg:.4f}; reaction swing in hold {(R.max() - R.min()) / P_tip:.1%}; "
          f"mean KE/stored {np.mean(ke) / np.mean(u):.2e}; viscous/external {h['viscous_J'][-1] / w_ext:.2e}")
    d = st.method
    assert np.all(d["mstate"][:, 0] == 0.0)      # elastic throughout: plasticity off
    assert np.all(d["alive"] > 0.0)
    assert abs(delta - delta_max) < 1e-6 * delta_max   # the tip is where it was put
    assert abs(ratio - 1.0) < 0.03
    assert abs(ratio_energy - 1.0) < 0.03
    assert 0.0 <= hg < 0.10


# ---- Hertz line contact under the tool's edge --------------------------------------------
#
# The tool's 5 µm edge fillet is pressed straight down (frictionless, the engine's penalty
# contact) into a matrix block 60 µm wide and 30 µm deep (bottom held, elastic) until a
# contact ≈ 2.4 µm wide carries P ≈ 0.83 N/mm: the width of a cutting contact (a 90° fibre
# layer under the edge, docs/fem.md "Hertz line contact"). Closed form (Hertz; Johnson,
# Contact Mechanics, 1985, §4.2): a rigid cylinder R on an elastic half-plane, plane strain,
# a = √(4PR/(πE*)), E* = E/(1 − ν²), p0 = 2P/(πa), and inside the body McEwen's (1949) field,
# here averaged over each element (6 × 6 Gauss points), what a one-point quad's stress can at
# best be. P is the measured contact force, so the far-field compliance of the finite block
# (which sets the approach, not a or p0 for a given P) does not enter. The block is 25 a
# wide and deep; that the finite block does not change the pressure by more than the finest
# mesh's 1.3 % (below) is measured, not derived.
#
# Mesh: seed s on a 6 × 3 µm window at the top centre, growing by 1.15 per element beyond
# (tensor grading). The tool moves 0.4 µm down with a triangular velocity over 20 shear
# transit times of the block, then holds; the contact forces are averaged over the hold.
# Measured (2026-12-25), a/s = 1.2 / 2.4 / 4.9 / 9.9 (s = 1 / 0.5 / 0.25 / 0.125 µm): the
# largest element compression is 0.75 / 0.88 / 0.95 / 0.98 p0 (Hertz element average 0.80 /
# 0.95 / 0.99 / 1.00 p0), so the FEM is 6.3 / 7.2 / 3.6 / 1.3 % below the element average:
# first order in s/a once a spans a few elements (the penalty's penetration, 0.079 / 0.044 /
# 0.023 / 0.012 µm, is proportional to s).

def _graded_line(fine, fine_to, total, ratio=1.15):
    """Node coordinates 0, s, 2s, … up to fine_to, then growing by `ratio` up to ≥ total."""
    xs = list(np.arange(0.0, fine_to + 0.5 * fine, fine))
    d = fine
    while xs[-1] < total:
        d *= ratio
        xs.append(xs[-1] + d)
    return np.array(xs)


def hertz_stress(x, z, a, p0):
    """McEwen's stresses (σx, σz, τxz) under a 2D Hertz pressure p0·√(1 − x²/a²); z ≥ 0 is the
    depth (McEwen 1949; Johnson, Contact Mechanics, §4.2, with its auxiliary m and n)."""
    A = a * a - x * x + z * z
    B = np.sqrt(A * A + 4.0 * x * x * z * z)
    m = np.sqrt(0.5 * (B + A))
    n = np.sign(x) * np.sqrt(np.maximum(0.5 * (B - A), 0.0))
    q = (z * z + n * n) / (m * m + n * n)
    sx = -(p0 / a) * (m * (1.0 + q) - 2.0 * z)
    sz = -(p0 / a) * m * (1.0 - q)
    txz = (p0 / a) * n * (m * m - z * z) / (m * m + n * n)
    return sx, sz, txz


def hertz_indentation(seed_um, depth_um=0.4, radius_um=5.0):
    xr = _graded_line(seed_um, 3.0, 30.0)
    xs = np.concatenate([-xr[:0:-1], xr])
    ys = -_graded_line(seed_um, 3.0, 30.0)[::-1]
    case = _case()
    mat = case.materials
    E, nu, rho = mat.matrix.E_GPa * 1e9, mat.matrix.nu, mat.matrix.density_kg_per_m3
    T = 20.0 * 30e-6 / math.sqrt(E / (2.0 * (1.0 + nu)) / rho)
    v = 2.0 * depth_um * 1e-6 / T                 # triangular velocity: travel = v T / 2
    ny_nodes = ys.size
    bottom = np.zeros((xs.size * ny_nodes, 2), bool)
    bottom[: xs.size] = True                      # the first node row is y = −30 µm
    # clearance 45°: the fillet's arc reaches R sin 45° = 3.5 µm behind its lowest point and
    # R sin 65° = 4.5 µm ahead (rake 25°), beyond the ≈ 1.2 µm contact half-width
    tool = (tool_geometry(radius_um * 1e-6, 25.0, 45.0, 20e-6, 20e-6), np.array([0.0, 0.0]))
    st, props, x = matrix_grid_model(
        xs, ys, yield_MPa=1e5, fixed=bottom, tool=tool,
        engine=dict(cutting_speed_m_per_s=1.0, direction=(0.0, -1.0), friction_mu=0.0,
                    program_t_s=(0.0, 0.5 * T, T),
                    program_v_m_per_s=((0.0, -v), (0.0, -v), (0.0, 0.0))))
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        run(st, S.run_block, n_steps=1, block_steps=1)
        while st.time < T:
            run(st, S.run_block, n_steps=2000, block_steps=2000)
        fy = np.zeros(x.shape[0])
        n = 0
        t_end = st.time + 0.25 * T
        while st.time < t_end:                      # hold: average the nodal contact forces
            run(st, S.run_block, n_steps=20, block_steps=20)
            fy -= st.fcon[:, 1]
            n += 1
        fy /= n
    finally:
        numba.set_num_threads(old)
    pm = props["matrix"]
    Es = float(pm[P.MAT_E]) / (1.0 - float(pm[P.MAT_NU]) ** 2)
    R = radius_um * 1e-6
    Pc = float(fy.sum())
    a = math.sqrt(4.0 * Pc * R / (math.pi * Es))
    p0 = 2.0 * Pc / (math.pi * a)
    quads = st.method["quads"]
    sg = st.method["stress"]
    fem = -np.array([principal_extremes(tuple(row))[1] for row in sg])
    g, w = np.polynomial.legendre.leggauss(6)
    W = np.outer(w, w) / 4.0
    c0 = x[quads].mean(axis=1)
    near = np.nonzero((np.abs(c0[:, 0]) < 3.0 * a) & (c0[:, 1] > -3.0 * a))[0]
    exact = np.zeros(near.size)
    for k, e in enumerate(near):
        lo, hi = x[quads[e]].min(axis=0), x[quads[e]].max(axis=0)
        xq, zq = np.meshgrid(0.5 * (lo[0] + hi[0]) + 0.5 * (hi[0] - lo[0]) * g,
                             -(0.5 * (lo[1] + hi[1]) + 0.5 * (hi[1] - lo[1]) * g), indexing="ij")
        sx, sz, txz = ((W * c).sum() for c in hertz_stress(xq, zq, a, p0))
        exact[k] = -principal_extremes((sx, sz, nu * (sx + sz), txz, 0.0, 0.0))[1]
    top = np.abs(x[:, 1]) < 1e-12
    loaded = top & (fy > 1e-6 * fy.max())
    h = st.history_dict()
    return dict(P=Pc, a=a, p0=p0, fem_peak=float(fem.max()), exact_peak=float(exact.max()),
                fem_at=c0[int(np.argmax(fem))], exact_at=c0[near[int(np.argmax(exact))]],
                span=float(np.ptp(x[loaded, 0])), plastic=float(np.abs(st.method["mstate"][:, 0]).max()),
                residual=abs(h["residual_J"][-1]) / h["external_tool_J"][-1],
                ke=0.5 * float(np.sum(st.m[:, None] * st.v ** 2)) / h["external_tool_J"][-1])


def test_hertz_stress_field_meets_its_surface_pressure():
    # the closed form itself: σz = −p(x) at the surface, σz = −p0/√(1 + z²/a²) on the axis
    a, p0 = 1.3, 2.0
    xs = np.array([-1.2, -0.5, 0.0, 0.7])
    _, sz, txz = hertz_stress(xs, np.full(4, 1e-12), a, p0)
    np.testing.assert_allclose(sz, -p0 * np.sqrt(1.0 - (xs / a) ** 2), rtol=1e-9)
    np.testing.assert_allclose(txz, 0.0, atol=1e-9)
    zs = np.linspace(0.01, 4.0, 4000)
    sx, sz, _ = hertz_stress(np.zeros_like(zs), zs, a, p0)
    zeta = zs / a
    # on the axis: σx = −p0 ((1 + 2ζ²)/√(1 + ζ²) − 2ζ), σz = −p0/√(1 + ζ²) (Johnson §4.2);
    # their half-difference peaks at 0.30 p0 at z = 0.78 a (the classic subsurface maximum)
    np.testing.assert_allclose(sx, -p0 * ((1 + 2 * zeta ** 2) / np.sqrt(1 + zeta ** 2) - 2 * zeta),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sz, -p0 / np.sqrt(1.0 + zeta ** 2), rtol=1e-12)
    tau = 0.5 * (sz - sx)
    k = int(np.argmax(np.abs(tau)))
    assert abs(abs(tau[k]) / p0 - 0.300) < 0.001 and abs(zs[k] / a - 0.786) < 0.002


def test_line_contact_under_the_tool_edge_converges_to_hertz():
    coarse, fine = hertz_indentation(0.5), hertz_indentation(0.25)
    for r, s in ((coarse, 0.5e-6), (fine, 0.25e-6)):
        print(f"Hertz s = {s * 1e6:.2f} µm: P = {r['P'] * 1e-3:.3f} N/mm, a = {r['a'] * 1e6:.3f} µm "
              f"(a/s {r['a'] / s:.1f}), peak compression FEM {r['fem_peak'] / r['p0']:.3f} p0, "
              f"element-average Hertz {r['exact_peak'] / r['p0']:.3f} p0, loaded span "
              f"{r['span'] * 1e6:.2f} µm (2a {2 * r['a'] * 1e6:.2f}), residual {r['residual']:.1e}, "
              f"KE {r['ke']:.1e} of the tool work")
        assert r["plastic"] == 0.0                # elastic: the closed form's premise
        assert r["residual"] < 1e-2 and r["ke"] < 1e-3    # balanced and quasi-static
        # the nodes carrying force span the Hertz width: each edge node may sit up to one
        # spacing outside the contact edge, where the penalty still holds a small force
        assert abs(r["span"] - 2.0 * r["a"]) <= 2.0 * s
        # the peak lies under the edge, in the top row (within one element of Hertz's)
        assert np.all(np.abs(r["fem_at"] - r["exact_at"]) <= 1.01 * s)
    err = [1.0 - r["fem_peak"] / r["exact_peak"] for r in (coarse, fine)]
    # first-order convergence (measured 7.2 % and 3.6 %): at a/s ≈ 5 within 5 % of the
    # element-averaged Hertz peak, and the error falls at least by 1/0.75 on halving s
    assert 0.0 <= err[1] < 0.05
    assert err[1] < 0.75 * err[0]
