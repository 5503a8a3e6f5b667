"""Verification of the SPH method with the SHARED material kernels, through the Python scene
API (cfrpcut.sph.api), at the numerics of the shipped cutting configs (issue 5 "Must show").

The kernel, smoothing length, artificial viscosity (and the rest of the numerics: tensile
control, cfl, skin) are read at test time from `configs/sph-2d-0deg.yaml` with
`SphParams.from_case(load_case(...))`; nothing here copies them. The materials are the
case's materials block through `props_from_config` (`api.materials_from_case`), and every
closed form takes its stiffness from the same props arrays (C of `orthotropic_props`,
K and G of `matrix_props`), so a slip in a kernel or in the SPH pipeline shows up.

(a) longitudinal pulse, uniaxial strain, two-station timing: √(C_ii/ρ) within 2 %;
(b) block between frictionless platens: the plane-strain closed form within 5 %;
(c) pre-stressed fibre under a prescribed rigid rotation of 90°: stress rotated within 1e-6,
    then a stretch along the rotated fibre axis answers with C11;
(d) elastic matrix plate, perturbed by 1 % of the spacing, in 2 % tension for 5000 steps:
    pairs ≥ 0.5 spacing and the stress uniform within 2 % (cross-sections and rms; single
    particles within 5 %) with the control on, the instability with it off.
"""

from pathlib import Path

import numba
import numpy as np
import pytest

from cfrpcut.config import load_case
from cfrpcut.materials import props as P
from cfrpcut.sph import api
from cfrpcut.sph import equations as eq
from cfrpcut.sph import step as S

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "sph-2d-0deg.yaml"


@pytest.fixture(scope="module")
def case():
    return load_case(CONFIG)


@pytest.fixture(autouse=True)
def one_thread():
    # small scenes: one thread avoids fork-join waits on a loaded machine (the results do not
    # depend on the thread count: tested in test_sph_equations / test_sph_cutting)
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)


def shipped_params(case):
    return api.SphParams.from_case(case)


def c0(props, which):
    """C_ii of the longitudinal wave along x from the props arrays (material frame)."""
    if which == "matrix":
        return P.matrix_p_wave_modulus(props["matrix"])          # K + 4G/3 = C11 of the matrix
    k = {"fibre-1": 0, "fibre-2": 1}[which]
    return props["fibre"][P.ORTHO_C0 + k]                       # C11 or C22 (by inversion of S)


# ------------------------------------------------------------------------------------------ (a)
def half_amplitude_arrival(t, v):
    """First time v reaches half its maximum (linear interpolation between samples)."""
    a = v.max()
    k = int(np.argmax(v >= 0.5 * a))
    return t[k - 1] + (0.5 * a - v[k - 1]) * (t[k] - t[k - 1]) / (v[k] - v[k - 1]), a


def pulse_speed(case, which):
    """Two-station speed c/c0 of a sin² velocity pulse (λ = 40 spacings) in a strip with roller
    lateral boundaries (top and bottom rows: v_y = 0), free ends."""
    params = shipped_params(case)
    s = params.spacing_m
    theta = 90.0 if which == "fibre-2" else 0.0     # fibre along x (C11) or across it (C22)
    props = api.materials_from_case(case, fibre_angle_deg=theta)
    phase = api.MATRIX if which == "matrix" else api.FIBRE
    dens = api.densities_from_case(case)
    nx, ny = 280, 5
    x = api.lattice(nx, ny, s)
    C = c0(props, which)
    c_ref = np.sqrt(C / dens[phase])
    # initial condition: v_x = V cos²(π(x − xc)/λ) for |x − xc| < λ/2 (a sin² pulse), no
    # stress: it splits into two pulses of half amplitude (d'Alembert), the right-going one
    # is timed. λ = 40 spacings (≥ 30); strain ½V/c = 1e-5 (linear, far from yield and Xt)
    lam_w, xc = 40 * s, 50 * s
    V = 2e-5 * c_ref
    xi = (x[:, 0] - xc) / lam_w
    v0 = np.zeros_like(x)
    v0[:, 0] = np.where(np.abs(xi) < 0.5, V * np.cos(np.pi * xi) ** 2, 0.0)
    scene = api.SphScene(x, s, phase=phase, props=props, params=params, densities=dens, v0=v0,
                         history_every=10 ** 9)
    scene.roller((x[:, 1] < s) | (x[:, 1] > (ny - 1) * s), axis=1)   # the lateral rows
    sim = scene.build()
    st1, st2 = 110 * s, 230 * s
    c1 = np.abs(x[:, 0] - (st1 + 0.5 * s)) < 0.1 * s
    c2 = np.abs(x[:, 0] - (st2 + 0.5 * s)) < 0.1 * s
    # each station is read until the main pulse's tail has passed it (+ 5 spacings), before
    # the left-going half, reflected at the free end x = 0, arrives (it trails by 2 xc)
    t_end1 = (st1 - xc + 0.5 * lam_w + 5 * s) / c_ref
    t_end2 = (st2 - xc + 0.5 * lam_w + 5 * s) / c_ref
    ts, v1, v2 = [], [], []
    while sim.time < t_end2:
        sim.run(n_steps=2, block_steps=2)   # samples every 2 steps (≈ 0.7 spacing of travel)
        ts.append(sim.time)
        v1.append(sim.v[c1, 0].mean())
        v2.append(sim.v[c2, 0].mean())
    ts, v1, v2 = np.array(ts), np.array(v1), np.array(v2)
    w1 = ts <= t_end1
    t1, a1 = half_amplitude_arrival(ts[w1], v1[w1])
    t2, a2 = half_amplitude_arrival(ts, v2)
    return (st2 - st1) / (t2 - t1) / c_ref, a2 / a1, np.abs(sim.v[:, 1]).max() / V


@pytest.mark.parametrize("which", ["matrix", "fibre-1", "fibre-2"])
def test_longitudinal_pulse_speed_with_shared_materials(case, which):
    c_ratio, att, vy = pulse_speed(case, which)
    # 2 % (the figure). Budget: the SPH dispersion of the shipped kernel at λ = 40
    # spacings (0.4-0.5 % slow, measured with all rows on rollers: 0.9955 matrix); the roller
    # rows carry σ_yy by their reactions but the rows between them see the free-surface
    # deficiency of the kernel sum and bulge a little (v_y ≈ 0.8 % of V for the matrix,
    # ν = 0.4), which softens the matrix pulse by another ≈ 0.9 % (measured 0.987; the fibre:
    # 0.995 along 1, 1.005 along 2, where ν is small); the time-stepping error O((c dt/λ)²)
    # < 1e-3 and the two-station half-amplitude timing, sampled every 2 steps (0.7 spacing)
    # and interpolated linearly at the inflection of the sin² edge, ≪ 1e-3. A plate wave
    # (free lateral faces, √(E/ρ(1−ν²))) would be 25 % slow for the matrix, the fibre's C11
    # with the wrong density 6 % off, C22 for C11 a factor 4: all fail.
    assert abs(c_ratio - 1.0) < 0.02, c_ratio
    # the right-going half keeps its amplitude within 5 % over 120 spacings (α = 0.1 of the
    # shipped config acts only on compressing pairs; measured 0.96-0.98)
    assert 0.95 < att < 1.02, att
    # uniaxial strain: the lateral motion stays small (measured 0.8 % of V for the matrix,
    # 0.1-0.2 % for the fibre). The bulge softens the pulse by about its v_y/V (0.9 % at
    # 0.8 % for the matrix, above): at 2 % it would take the whole speed budget
    assert vy < 0.02, vy


# ------------------------------------------------------------------------------------------ (b)
def plane_strain_closed_form(props, which):
    """(σ_yy/ε_yy, ε_xx/ε_yy) of plane-strain compression along y with σ_xx = 0, ε_zz = 0:
    σ = C ε restricted to (xx, yy) gives ε_xx = −C12/C11 ε_yy, σ_yy = (C22 − C12²/C11) ε_yy.
    Matrix: C11 = C22 = K + 4G/3, C12 = K − 2G/3 (→ E/(1 − ν²), −ν/(1 − ν)); EHM at θ = 0:
    its C (material axes 1 = x, 2 = y, 3 = z) from the props (inversion of S)."""
    if which == "matrix":
        K, G = props["matrix"][P.MAT_K], props["matrix"][P.MAT_G]
        C11 = C22 = K + 4.0 * G / 3.0
        C12 = K - 2.0 * G / 3.0
    else:
        c = props["ehm"][P.ORTHO_C0:P.ORTHO_C0 + 9]
        C11, C22, C12 = c[0], c[1], c[3]
    return C22 - C12 * C12 / C11, -C12 / C11


def platen_compression(case, which, strain=2e-3, n=16, ramp_transits=10.0, samples=4):
    params = shipped_params(case)
    s = params.spacing_m
    props = api.materials_from_case(case, fibre_angle_deg=0.0)
    dens = api.densities_from_case(case)
    phase = api.MATRIX if which == "matrix" else api.EHM
    x = api.lattice(n, n, s)
    H = (n - 1) * s                                      # distance between the platen rows
    M = P.matrix_p_wave_modulus(props["matrix"]) if which == "matrix" else \
        props["ehm"][P.ORTHO_C0 + 1]
    c = np.sqrt(M / dens[phase])
    T0 = H / c                                           # one transit of the block
    Tr = ramp_transits * T0
    d = strain * H                                       # platen travel
    V = d / (0.5 * Tr + 2.0 * Tr)                        # ramp, then 2 Tr at constant speed

    def v_top(t):                                        # slow cosine ramp, then constant
        r = 0.5 * (1.0 - np.cos(np.pi * t / Tr)) if t < Tr else 1.0
        return (0.0, -V * r)

    bottom, top = x[:, 1] < s, x[:, 1] > (n - 1) * s
    scene = api.SphScene(x, s, phase=phase, props=props, params=params, densities=dens,
                         history_every=10 ** 9)
    scene.roller(bottom, axis=1)                        # frictionless platens: v_y only
    scene.velocity_program(top, v_top, axes=(1,))
    mid = np.flatnonzero(bottom)[n // 2]                 # the bottom row's middle particle
    scene.fix(np.arange(n * n) == mid, axis=0)          # one particle pinned in x
    sim = scene.build()
    # layers 3 spacings inside the edges (outside the boundary rows' kernel deficiency)
    j = np.round(x[:, 1] / s - 0.5).astype(int)
    i = np.round(x[:, 0] / s - 0.5).astype(int)
    band = np.abs(j - 0.5 * (n - 1)) <= 0.2 * n           # the middle rows, for the width
    lo_y, hi_y, lo_x, hi_x = j == 3, j == n - 4, (i == 3) & band, (i == n - 4) & band
    inner = (i >= 3) & (i <= n - 4) & (j >= 3) & (j <= n - 4)
    L0y = x[hi_y, 1].mean() - x[lo_y, 1].mean()
    L0x = x[hi_x, 0].mean() - x[lo_x, 0].mean()
    t_end = 2.5 * Tr
    out = []
    for k in range(1, samples + 1):
        sim.run(t_end=t_end * (1 - (samples - k) * 0.05), block_steps=10)
        xs = sim.x
        eyy = (xs[hi_y, 1].mean() - xs[lo_y, 1].mean()) / L0y - 1.0
        exx = (xs[hi_x, 0].mean() - xs[lo_x, 0].mean()) / L0x - 1.0
        syy = sim.stress[inner, 1].mean()
        sxx = sim.stress[inner, 0].mean()
        out.append((eyy, exx, syy, sxx, sim.step))
    # the boundary conditions did what they say: the bottom platen row kept y, the pinned
    # particle x (exactly: prescribed DOFs are never integrated), the top row moved the
    # programmed travel V(t − Tr/2) (within 1 %: the per-block staircase of the ramp), and
    # the platen rows slid in x (frictionless): their end particles by more than half the
    # closed-form lateral displacement |C12/C11 ε_yy|(n − 1)s/2
    assert np.array_equal(sim.x[bottom, 1], x[bottom, 1]) and sim.x[mid, 0] == x[mid, 0]
    travel = x[top, 1].mean() - sim.x[top, 1].mean()
    assert abs(travel / (V * (sim.time - 0.5 * Tr)) - 1.0) < 0.01, travel
    closed = plane_strain_closed_form(props, which)
    u_edge = abs(closed[1] * out[-1][0]) * 0.5 * (n - 1) * s
    for row in (bottom, top):
        assert np.abs(sim.x[row, 0] - x[row, 0]).max() > 0.5 * u_edge
    return out, closed


@pytest.mark.parametrize("which", ["matrix", "ehm"])
def test_platen_compression_plane_strain_closed_form(case, which):
    out, (E_ps, ratio) = platen_compression(case, which)
    for eyy, exx, syy, sxx, _ in out:                   # 4 instants over the last 15 % of the run
        # 5 % (the figure). Budget: the SPH consistency error of the interior stress
        # between the boundary rows (≈ 0.3 % of σ per the uniform-stress test in
        # docs/sph.md), the geometric nonlinearity at ε = 0.15 % (Cauchy vs Biot, O(ε)), the
        # quasi-static error of the slow ramp (10 transits, then constant speed: measured
        # variation between the 4 instants < 0.03 %); the hourglass control adds its share
        # through the non-affine boundary layers (measured: σ_yy/(E' ε_yy) = 1.016 matrix,
        # 0.998 EHM; 1.003 for the matrix with the control off). Using E (uniaxial stress)
        # instead of E/(1 − ν²) would be 19 % off for the matrix; a C with 2G shear (the
        # Eq. 2 slip) or a mis-rotated EHM frame (C11 for C22) fails by far more.
        assert eyy < -1e-3                              # the block was compressed
        assert abs(syy / (E_ps * eyy) - 1.0) < 0.05, syy / (E_ps * eyy)
        # lateral strain −C12/C11 ε_yy (the plane-strain Poisson ratio, −ν/(1 − ν) for the
        # matrix), the width measured on the middle rows: near the platen rows the SPH block
        # barrels slightly (the width measured next to them is 5 % short for the matrix,
        # 6 % for the EHM at 16 particles, 2.6 % at 28: a boundary layer of the discretisation,
        # reported in docs/sph.md); in the middle measured 0.996 matrix, 1.003 EHM
        assert abs(exx / (ratio * eyy) - 1.0) < 0.05, exx / (ratio * eyy)
        # free sides: σ_xx ≈ 0 against σ_yy (measured 2.4 % matrix, 0.2 % EHM; the same
        # boundary layer, shrinking with the block: 1.6 % at 28 particles)
        assert abs(sxx) < 0.05 * abs(syy), sxx / syy


# ------------------------------------------------------------------------------------------ (c)
def rotate_then_stretch(case, theta_deg, n_rot=900, n_str=100):
    """A block of fibre points, each pre-stretched along its material axes, is turned by a
    prescribed rigid rotation of 90° (∇v = ω(e_y⊗e_x − e_x⊗e_y)), then stretched along the
    turned fibre axis n (∇v = ε̇ n⊗n). F is integrated by the SPH's own
    `equations.update_deformation` (Hughes–Winget), the stress by the SPH pipeline's
    `step.material_update` with the case's fibre props (the shared kernel)."""
    props = api.materials_from_case(case, fibre_angle_deg=theta_deg)
    pf = props["fibre"]
    n = 12
    th = np.radians(theta_deg)
    a1 = np.array([np.cos(th), np.sin(th)])
    a2 = np.array([-np.sin(th), np.cos(th)])
    rng = np.random.default_rng(5)
    e1 = rng.uniform(0.5e-3, 2e-3, n)                   # below Xt/E1 = 1.5 %: elastic
    e2 = rng.uniform(-3e-3, 3e-3, n)
    F = np.empty((n, 2, 2))
    for k in range(n):                                  # U0 = I + e1 a1⊗a1 + e2 a2⊗a2
        F[k] = np.eye(2) + e1[k] * np.outer(a1, a1) + e2[k] * np.outer(a2, a2)
    F_old = F.copy()
    rho = np.full(n, 1780.0)
    m = rho * 1e-12
    stress, shat = np.zeros((n, 6)), np.zeros((n, 6))
    mstate, fstate = np.zeros((n, P.MAT_NSTATE)), np.zeros((n, P.ORTHO_NSTATE))
    phase = np.full(n, api.FIBRE, np.int64)
    w_pl, w_dmg, bad = np.zeros(n), np.zeros(n), np.zeros(n, np.uint8)

    def update(gradv, dt):
        F_old[:] = F
        eq.update_deformation(F, rho, gradv, dt)
        S.material_update(F_old, F, stress, shat, mstate, fstate, phase, m, rho, pf,
                          props["matrix"], props["ehm"], w_pl, w_dmg, bad, np.ones(n), 0.0, 0.0)

    update(np.zeros((n, 2, 2)), 0.0)                    # the pre-stress σ0(F0)
    sig0 = stress.copy()
    dt = 1e-9
    # Hughes–Winget turns a pure spin ω by exactly 2 atan(ω dt/2) per step (Cayley): ω so
    # that n_rot steps make exactly 90°
    omega = 2.0 / dt * np.tan(0.25 * np.pi / n_rot)
    spin = np.zeros((n, 2, 2))
    spin[:, 0, 1], spin[:, 1, 0] = -omega, omega
    for _ in range(n_rot):
        update(spin, dt)
    sig_rot = stress.copy()
    F_rot = F.copy()
    nf = np.array([-a1[1], a1[0]])                      # the fibre axis turned by +90°
    rate = 1e-4 / (n_str * dt)                          # a stretch of 1e-4 in total
    stretch = np.zeros((n, 2, 2))
    stretch[:] = rate * np.outer(nf, nf)
    for _ in range(n_str):
        update(stretch, dt)
    return dict(sig0=sig0, sig_rot=sig_rot, sig_str=stress.copy(), F_rot=F_rot, F=F.copy(),
                e1=e1, nf=nf, pf=pf, fstate=fstate.copy(), bad=bad.copy())


def voigt2(s):
    """In-plane (2, 2) tensors of Voigt (n, 6) stresses."""
    return np.stack([np.stack([s[:, 0], s[:, 3]], -1), np.stack([s[:, 3], s[:, 1]], -1)], -2)


@pytest.mark.parametrize("theta", [0.0, 45.0])
def test_prestressed_fibre_rigid_rotation_then_stretch_along_turned_axis(case, theta):
    r = rotate_then_stretch(case, theta)
    assert not r["bad"].any() and not r["fstate"].any()  # elastic, no criterion fired
    R = np.array([[0.0, -1.0], [1.0, 0.0]])             # +90° about z
    s0, sr = voigt2(r["sig0"]), voigt2(r["sig_rot"])
    expect = R @ s0 @ R.T
    scale = np.abs(s0).max()
    assert scale > 1e8                                  # a real pre-stress (≈ C11·e1, GPa)
    # 1e-6 of the pre-stress (the figure): Hughes–Winget makes each step an exact
    # rotation, so U stays U0 to round-off (≈ 900 × 1e-16); the kernel's polar
    # decomposition and G σ̂ Gᵀ add round-off only. A spin integrated by forward Euler
    # (ΔF = I + dt W) would stretch U by (1 + (ω dt)²)^(n/2) − 1 ≈ 1.4e-3; a hypoelastic
    # update without the rotating frame leaves the stress unturned (error ≈ 1).
    assert np.abs(sr - expect).max() < 1e-6 * scale, np.abs(sr - expect).max() / scale
    # out-of-plane stress σ_zz and the (zero) transverse shears unchanged by the rotation
    assert np.abs(r["sig_rot"][:, 2] - r["sig0"][:, 2]).max() < 1e-6 * scale
    # the stretch along the turned fibre axis nf: F_new = (I + δ nf⊗nf) F_rot, and with U0
    # coaxial with the material axes U_new = (I + δ a1⊗a1) U0, so the Biot strain along the
    # fibre grows by δ(1 + e1) and σ_nn by C11·δ(1 + e1) (σ across it by C12·δ(1 + e1))
    nf = r["nf"]
    Fr, Fn = r["F_rot"], r["F"]
    G = Fn @ np.linalg.inv(Fr)                         # the stretch increment, SPH-integrated
    delta = np.einsum("i,kij,j->k", nf, G, nf) - 1.0
    # it is the prescribed one: Hughes–Winget of ∇v = ε̇ nf⊗nf is the exact product of
    # (1 + a)/(1 − a), a = ½dt ε̇, and nothing else (round-off)
    a = 0.5 * 1e-9 * 1e-4 / (100 * 1e-9)
    assert np.allclose(delta, ((1 + a) / (1 - a)) ** 100 - 1.0, rtol=1e-9, atol=0)
    # (the product F_new F_rot⁻¹ carries ~100 ulp of round-off)
    assert np.abs(G - np.eye(2) - delta[:, None, None] * np.outer(nf, nf)).max() < 1e-12
    dsig = voigt2(r["sig_str"]) - sr
    dnn = np.einsum("i,kij,j->k", nf, dsig, nf)
    C11 = r["pf"][P.ORTHO_C0 + 0]
    tangent = dnn / (delta * (1.0 + r["e1"]))
    # 1e-6: the law is linear in the Biot strain (σ̂ = C ε̂) and the rotation is exact to
    # round-off, so C11 is returned to the round-off of σ0/Δσ (≈ 1e-16 × 20); a stress that
    # did not turn with the material would answer with C22, an order of magnitude softer
    assert np.abs(tangent / C11 - 1.0).max() < 1e-6, tangent / C11


# ------------------------------------------------------------------------------------------ (d)
def plate_in_tension(case, control, strain=0.02, hold_steps=5000, nx=40, ny=12, ramp_transits=10.0):
    """An elastic matrix plate (plasticity off), positions perturbed by up to 1 % of the
    spacing, stretched to `strain` along x by its end layers (three columns each, > 2h), then
    held for `hold_steps` steps. The end columns move affinely, v_x = ε̇(t)(x − x_mid), free in
    y (one particle pinned in y), so the plate is in uniaxial stress all along, with no end
    effect; ε̇ = 2ε/Tr sin²(πt/Tr) over Tr = 10 transits of the plate (a slow ramp)."""
    params = api.numerics(case=case) if control else api.numerics(case=case, tensile_control=False)
    s = params.spacing_m
    props = api.materials_from_case(case, fibre_angle_deg=0.0)
    m = case.materials.matrix
    # plasticity off: a yield stress 1000 × the plate's stress (the kernel stays elastic)
    props["matrix"] = api.materials(matrix={"E_GPa": m.E_GPa, "nu": m.nu,
                                            "hardening": [(0.0, 1e5), (1.0, 2e5)]})["matrix"]
    dens = api.densities_from_case(case)
    x0 = api.lattice(nx, ny, s)
    x = x0 + 0.01 * s * np.random.default_rng(7).uniform(-1.0, 1.0, x0.shape)
    ix = np.round(x0[:, 0] / s - 0.5).astype(int)
    jy = np.round(x0[:, 1] / s - 0.5).astype(int)
    c = np.sqrt(P.matrix_p_wave_modulus(props["matrix"]) / dens[api.MATRIX])
    Tr = ramp_transits * nx * s / c

    def rate(t):
        return 2.0 * strain / Tr * np.sin(np.pi * t / Tr) ** 2 if t < Tr else 0.0

    scene = api.SphScene(x, s, phase=api.MATRIX, props=props, params=params, densities=dens,
                         history_every=10 ** 9)
    for k in (0, 1, 2, nx - 3, nx - 2, nx - 1):
        xk = (k + 0.5 - 0.5 * nx) * s
        scene.velocity_program(ix == k, lambda t, xk=xk: (rate(t) * xk, 0.0), axes=(0,))
    scene.fix((ix == 0) & (jy == ny // 2), axis=1)
    sim = scene.build()
    sim.run(t_end=Tr, block_steps=10)
    n_ramp = sim.step
    sim.run(n_steps=hold_steps, block_steps=100)
    inner = (ix >= 6) & (ix < nx - 6)                   # 3 columns (> 2h) inside the end layers
    sxx = sim.stress[:, 0]
    mean = sxx[inner].mean()
    cols = np.array([sxx[ix == k].mean() for k in range(6, nx - 6)])   # cross-section means
    a, b = ix == 6, ix == nx - 7
    exx = (sim.x[b, 0].mean() - sim.x[a, 0].mean()) / (x[b, 0].mean() - x[a, 0].mean()) - 1.0
    d = np.sqrt(((sim.x[:, None, :] - sim.x[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    E_ps = props["matrix"][P.MAT_E] / (1.0 - props["matrix"][P.MAT_NU] ** 2)
    return dict(n_ramp=n_ramp, steps=sim.step, min_pair=d.min() / s, exx=exx,
                mean_over_closed=mean / (E_ps * np.log1p(exx)),
                col_dev=np.abs(cols / mean - 1.0).max(), particle_rms=np.std(sxx[inner]) / mean,
                particle_dev=np.abs(sxx[inner] / mean - 1.0).max(),
                syy=np.abs(sim.stress[inner, 1]).mean() / mean)


def test_plate_in_tension_stable_with_the_shipped_control(case):
    r = plate_in_tension(case, control=True)
    # the strain reached: the end layers are driven to exactly 2 %; the interior's, from its
    # layers 6 and 33, follows within 1 % unless the plate slipped or necked (measured 0.0200)
    assert r["steps"] - r["n_ramp"] == 5000 and abs(r["exx"] / 0.02 - 1.0) < 0.01
    assert r["min_pair"] >= 0.5  # the bound; measured 0.969 (0.58 with the control off)
    # uniaxial stress: σ_xx = E/(1 − ν²) ln(1 + ε) (the kernel's rate form integrates a stretch
    # of fixed axes to the logarithmic strain; ln 1.02 is 1 % under 0.02, so a small-strain
    # closed form would be off by that). 2 %: the hourglass control stiffens by ≤ 1.3 % (the
    # platen test) and the SPH consistency error is ≈ 0.3 %; measured 0.9996
    assert abs(r["mean_over_closed"] - 1.0) < 0.02, r["mean_over_closed"]
    assert r["syy"] < 0.02                               # free sides: σ_yy ≈ 0 (measured 0.4 %)
    # "uniform within 2 %": every cross-section carries the same force (measured 0.9 %), and
    # the particles scatter about it by 1.3 % rms. The largest single particle is 3.5 % off:
    # the 1 % disorder leaves a bounded per-particle scatter, which balances the symmetric
    # form's zeroth-order error on a disordered set (docs/sph.md). Bounded at 5 %; it does not
    # grow (the rms was 1.3 % at each of ten checkpoints over the hold)
    assert r["col_dev"] < 0.02, r["col_dev"]
    assert r["particle_rms"] < 0.02, r["particle_rms"]
    assert r["particle_dev"] < 0.05, r["particle_dev"]


def test_plate_in_tension_unstable_without_the_control(case):
    # the shipped numerics with the control off: the particles pair up (measured min distance
    # 0.58 spacing) and the stress field breaks up (sections 54 % off, mean stress a quarter)
    r = plate_in_tension(case, control=False)
    assert r["min_pair"] < 0.75
    assert r["col_dev"] > 0.2


# ------------------------------------------------------------------------------ API with a tool
def test_api_rigid_tool_indents_a_block(case):
    """The API's tool path: the case's tool profile pressed 0.2 spacing into a matrix block
    (fixed bottom layers) at 1 m/s after a ramp: engine contact and energies."""
    params = api.numerics(case=case)
    s = params.spacing_m
    n = 14
    x = api.lattice(n, 8, s)
    t = case.tool
    tool = api.Tool.from_profile(edge_radius_m=t.edge_radius_um * 1e-6, rake_deg=t.rake_deg,
                                 clearance_deg=t.clearance_deg, rake_length_m=4 * s,
                                 flank_length_m=4 * s, start_m=(0.5 * n * s, 8.1 * s),
                                 speed_m_per_s=1.0, direction=(0.0, -1.0),
                                 ramp_travel_m=0.1 * s, friction_mu=case.contact.friction)
    scene = api.SphScene(x, s, phase=api.MATRIX, props=api.materials_from_case(case),
                         params=params, densities=api.densities_from_case(case), tool=tool)
    scene.fix(x[:, 1] < 3 * s)
    sim = scene.build()
    t_end = (0.1 * s + 0.2 * s) / 1.0 + 0.1 * s / 1.0      # ramp (2 d/V), then 0.2 s more
    sim.run(t_end=t_end)
    h = sim.history()
    from cfrpcut.engine import layout as L
    assert np.all(np.isfinite(sim.x)) and sim.time >= t_end
    # the tool pushes down: the workpiece pushes it up (Ft > 0, DESIGN.md) and the fixed
    # layers carry it: Ry = Ft within 10 % (the block is loaded dynamically at 1 m/s, so
    # the two differ by the momentum change of the block; measured 0.3 % at the end, 1.5 %
    # early in the contact)
    Ft = h["Ft_N"][-1]
    assert Ft > 0
    assert abs(h["Ry_N"][-1] - Ft) < 0.1 * Ft
    # penetration bounded by the engine's penalty (half a spacing is the health limit;
    # measured 0.01 spacing at Ft = 440 N/m)
    assert h["max_penetration_m"].max() < 0.1 * s
    # energy balance: the engine's residual against the tool's external work (the issue's
    # 5 %; measured 2e-6, the trapezoid bookkeeping's O(dt²) and round-off). The second bound,
    # 50 × the measured one, catches a term left out of the balance or booked twice (contact,
    # friction, viscous, control work) down to 0.01 % of the tool work
    w = h["external_tool_J"][-1]
    assert w > 0 and abs(h["residual_J"][-1]) < 0.05 * w
    assert abs(h["residual_J"][-1]) < 1e-4 * w
    assert int(sim.state.isc[L.I_STEP]) == sim.step


def test_api_docstring_example_runs():
    # the module docstring's example is the API's documentation: it must run as written
    import doctest
    res = doctest.testmod(api, verbose=False)
    assert res.attempted > 5 and res.failed == 0


def test_release_ramps_the_degradation_in_over_its_steps(case):
    """damage.sph.release_steps = k (an experiment; default 0, the degradation at once): a
    damaged matrix point's stress is (1 − D(1 − r)) σ̄ and a damaged fibre point's
    σ_d + r (σ_u − σ_d), r falling from 1 by 1/k a step, then the degraded stress for good.
    σ̄, σ_u and σ_d from the same kernels (exact to round-off: 1e-12 relative)."""
    props = api.materials_from_case(case, fibre_angle_deg=30.0)
    pf, pm, pe = props["fibre"], props["matrix"], props["ehm"]
    k_rel = 4
    F = np.array([np.eye(2) + np.array([[2e-3, 1e-3], [1e-3, -1e-3]])] * 2)
    F_old = F.copy()
    rho = np.full(2, 1500.0)
    m = rho * 1e-12
    stress, shat = np.zeros((2, 6)), np.zeros((2, 6))
    shat[0] = [20e6, -5e6, 3e6, 4e6, 0.0, 0.0]            # the matrix point's effective stress (elastic)
    mstate, fstate = np.zeros((2, P.MAT_NSTATE)), np.zeros((2, P.ORTHO_NSTATE))
    mstate[0, 2] = 1.0                                   # damaged
    fstate[1, 0] = fstate[1, 1] = 1.0                    # damaged (failed)
    phase = np.array([api.MATRIX, api.FIBRE], np.int64)
    w_pl, w_dmg, bad = np.zeros(2), np.zeros(2), np.zeros(2, np.uint8)

    def update(release, n_rel):
        S.material_update(F_old, F, stress, shat, mstate, fstate, phase, m, rho, pf, pm, pe,
                          w_pl, w_dmg, bad, release, float(n_rel), 0.0)
        return stress.copy()

    sig_d = update(np.ones(2), 0)                        # the degraded stress, at once
    intact_f = fstate.copy()
    intact_f[1, 0] = 0.0                                 # the same point, not degraded
    sig_u = sig_d.copy()
    S.material_update(F_old, F, sig_u, shat.copy(), np.zeros_like(mstate), intact_f, phase, m, rho,
                      pf, pm, pe, w_pl, w_dmg, bad, np.ones(2), 0.0, 0.0)
    D = pm[P.MAT_D]
    assert np.allclose(sig_u[0] * (1.0 - D), sig_d[0], rtol=1e-12, atol=0.0)
    assert not np.allclose(sig_u[1], sig_d[1], rtol=1e-3)
    release = np.ones(2)
    for step in range(1, k_rel + 2):
        sig = update(release, k_rel)
        r = max(1.0 - step / k_rel, 0.0)
        assert release == pytest.approx([r, r], abs=1e-15)
        assert np.allclose(sig, sig_d + r * (sig_u - sig_d), rtol=1e-12, atol=1e-12 * np.abs(sig_u).max())


def test_unilateral_damage_keeps_the_pressure_of_a_damaged_matrix_point_in_compression(case):
    """SphParams(damage_unilateral=True) (an experiment, off by default): a damaged matrix point
    answers with (1 − D) ŝ + p̂ I when its effective pressure p̂ < 0 and (1 − D) σ̄ when p̂ ≥ 0
    (Eq. 1 as the paper applies it, the default); an intact point is not touched. Exact to
    round-off (1e-12 relative): the same kernel, then the hydrostatic part put back."""
    props = api.materials_from_case(case, fibre_angle_deg=30.0)
    pf, pm, pe = props["fibre"], props["matrix"], props["ehm"]
    D = pm[P.MAT_D]
    n = 3
    F = np.array([np.eye(2)] * n)
    rho = np.full(n, 1200.0)
    m = rho * 1e-12
    shat = np.array([[-30e6, -10e6, -20e6, 5e6, 0.0, 0.0],     # p̂ = −20 MPa, damaged
                     [30e6, 10e6, 20e6, 5e6, 0.0, 0.0],        # p̂ = +20 MPa, damaged
                     [-30e6, -10e6, -20e6, 5e6, 0.0, 0.0]])    # compressed, intact
    mstate = np.zeros((n, P.MAT_NSTATE))
    mstate[:2, 2] = 1.0
    phase = np.full(n, api.MATRIX, np.int64)

    def update(unilateral):
        stress = np.zeros((n, 6))
        S.material_update(F.copy(), F.copy(), stress, shat.copy(), mstate.copy(), np.zeros((n, P.ORTHO_NSTATE)),
                          phase, m, rho, pf, pm, pe, np.zeros(n), np.zeros(n), np.zeros(n, np.uint8),
                          np.ones(n), 0.0, unilateral)
        return stress

    paper, uni = update(0.0), update(1.0)
    tol = dict(rtol=1e-12, atol=1e-12 * 30e6)
    assert np.allclose(paper[0], (1 - D) * shat[0], **tol)           # the default degrades it all
    p = -20e6
    want = (1 - D) * shat[0]
    want[:3] += D * p                                                # = (1 − D)(ŝ + p̂I) + D p̂ I
    assert np.allclose(uni[0], want, **tol)
    assert np.mean(uni[0][:3]) == pytest.approx(p, rel=1e-12)         # the whole pressure
    assert np.allclose(uni[1], paper[1], **tol)                      # tension: degraded as before
    assert np.allclose(uni[2], paper[2], **tol) and np.allclose(uni[2], shat[2], **tol)  # intact


def test_unilateral_damage_keeps_the_volumetric_energy_of_a_point_damaged_in_compression(case):
    """In the step a matrix point is damaged (ω_D reaches 1) the kernel books D·W̄e as damage
    dissipation, W̄e = p̂²/2K + ŝ:ŝ/4G; with damage_unilateral under compression the volumetric
    part D p̂²/2K stays stored (the pressure is kept), so exactly that much less is booked. In
    tension both book D·W̄e. Per particle, × its volume m/ρ (1e-12 relative)."""
    props = api.materials_from_case(case, fibre_angle_deg=30.0)
    pf, pm, pe = props["fibre"], props["matrix"], props["ehm"]
    D, K, G = pm[P.MAT_D], pm[P.MAT_K], pm[P.MAT_G]
    F = np.array([np.eye(2)] * 2)
    rho = np.full(2, 1200.0)
    m = rho * 1e-12
    shat = np.array([[-30e6, -10e6, -20e6, 5e6, 0.0, 0.0],     # p̂ = −20 MPa
                     [30e6, 10e6, 20e6, 5e6, 0.0, 0.0]])       # p̂ = +20 MPa
    mstate = np.zeros((2, P.MAT_NSTATE))
    mstate[:, 1] = 1.0                                         # ω_D = 1: damaged in this step
    phase = np.full(2, api.MATRIX, np.int64)

    def booked(unilateral):
        w_dmg, ms = np.zeros(2), mstate.copy()
        S.material_update(F.copy(), F.copy(), np.zeros((2, 6)), shat.copy(), ms, np.zeros((2, P.ORTHO_NSTATE)),
                          phase, m, rho, pf, pm, pe, np.zeros(2), w_dmg, np.zeros(2, np.uint8),
                          np.ones(2), 0.0, unilateral)
        assert np.all(ms[:, 2] == 1.0)
        return w_dmg

    vol = m / rho
    p = shat[:, :3].mean(axis=1)
    dev = shat.copy()
    dev[:, :3] -= p[:, None]
    we = 0.5 * p ** 2 / K + 0.25 * (np.sum(dev[:, :3] ** 2, axis=1) + 2.0 * np.sum(dev[:, 3:] ** 2, axis=1)) / G
    assert booked(0.0) == pytest.approx(D * we * vol, rel=1e-12)
    want = D * we * vol
    want[0] -= D * 0.5 * p[0] ** 2 / K * vol[0]
    assert booked(1.0) == pytest.approx(want, rel=1e-12)
