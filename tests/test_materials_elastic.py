"""Fibre, EHM and orthotropic elasticity against closed forms; objective large rotations.

Closed forms are written here from the engineering constants (Lekhnitskii/Jones forms of the
orthotropic stiffness), independent of the package's compliance inversion.
Round-off tolerances: the stiffness comes from inverting a 3x3 compliance block whose
condition number is below 100 for these constants, so 1e-12 relative is > 100x the
expected round-off (~1e-14) and any wrong term (a swapped ν, a factor 2 on shear) is
caught by orders of magnitude.
"""

import math

import numpy as np
import pytest

from cfrpcut.materials import data
from cfrpcut.materials import props as P
from cfrpcut.materials.ehm import ehm_stress_material, ehm_update
from cfrpcut.materials.fibre import fibre_material_strain, fibre_stress_material, fibre_update
from cfrpcut.materials.kinematics import polar_decomposition, rotation_z
from cfrpcut.materials.matrix import matrix_update
from cfrpcut.materials.orthotropic import engineering_constants
from cfrpcut.materials.voigt import principal_extremes

GPa = 1e9
FIB = data.FIBRE
EHM = data.EHM
D1, D2, D3 = data.SPH_DAMAGE["d1"], data.SPH_DAMAGE["d2"], data.SPH_DAMAGE["d3"]
RTOL = 1e-12  # see module docstring


def consts(tab, d1=0.0, d2=0.0, d3=0.0):
    """Engineering constants (SI) of Table 1 with the paper's degradation (Eq. 2, lower block)."""
    E1, E2 = tab["E1_GPa"] * GPa * (1 - d1), tab["E2_GPa"] * GPa * (1 - d2)
    E3 = tab["E2_GPa"] * GPa * (1 - d3)
    nu12 = tab["nu12"] * (1 - d1)
    nu13 = tab["nu12"] * (1 - d1)
    nu23 = tab["nu23"] * (1 - d2)
    G12 = tab["G12_GPa"] * GPa * (1 - d1) * (1 - d2)
    G13 = tab["G12_GPa"] * GPa * (1 - d1) * (1 - d3)
    G23 = tab["G23_GPa"] * GPa * (1 - d2) * (1 - d3)
    return dict(E1=E1, E2=E2, E3=E3, nu12=nu12, nu13=nu13, nu23=nu23, G12=G12, G13=G13, G23=G23)


def closed_form_C(c):
    """Orthotropic stiffness from engineering constants (Jones, Mechanics of Composite
    Materials, eq. 2.26-2.27): the correct form of the paper's Eq. 2 (data.md slip)."""
    E1, E2, E3 = c["E1"], c["E2"], c["E3"]
    n12, n13, n23 = c["nu12"], c["nu13"], c["nu23"]
    n21, n31, n32 = n12 * E2 / E1, n13 * E3 / E1, n23 * E3 / E2
    N = 1 - n12 * n21 - n23 * n32 - n31 * n13 - 2 * n21 * n32 * n13
    C = np.zeros((6, 6))
    C[0, 0] = (1 - n23 * n32) * E1 / N
    C[1, 1] = (1 - n13 * n31) * E2 / N
    C[2, 2] = (1 - n12 * n21) * E3 / N
    C[0, 1] = C[1, 0] = (n21 + n31 * n23) * E1 / N
    C[0, 2] = C[2, 0] = (n31 + n21 * n32) * E1 / N
    C[1, 2] = C[2, 1] = (n32 + n12 * n31) * E2 / N
    C[3, 3], C[4, 4], C[5, 5] = c["G12"], c["G23"], c["G13"]
    return C


def material_response(props, eps, state=None):
    st = np.zeros(2) if state is None else state
    sig = np.zeros(6)
    fibre_stress_material(np.asarray(eps, float), st, props, sig)
    return sig


def probe_global_stiffness(props, h=1e-4, state=None):
    """Global 6x6 stiffness seen through the F-based kernel: F = I + ε symmetric PD has
    R = I and U = F exactly, so the probe is linear (no geometric error)."""
    C = np.zeros((6, 6))
    for b in range(6):
        e = np.zeros(6)
        e[b] = h
        F = np.eye(3) + np.array([[e[0], e[3] / 2, e[5] / 2],
                                  [e[3] / 2, e[1], e[4] / 2],
                                  [e[5] / 2, e[4] / 2, e[2]]])
        st = np.zeros(2) if state is None else state.copy()
        sig = np.zeros(6)
        ok, _ = fibre_update(F, st, props, sig)
        assert ok
        C[:, b] = sig / h
    return C


@pytest.mark.parametrize("tab,kind", [(FIB, "fibre"), (EHM, "ehm")])
@pytest.mark.parametrize("axis", [0, 1])
def test_uniaxial_stress_and_strain(tab, kind, axis):
    props = P.fibre_props() if kind == "fibre" else P.ehm_props()
    c = consts(tab)
    E = [c["E1"], c["E2"]][axis]
    sig0 = 1e8  # 100 MPa, below every strength
    # uniaxial stress: strains from the engineering constants directly
    eps = np.zeros(6)
    if axis == 0:
        eps[:3] = [sig0 / E, -c["nu12"] * sig0 / E, -c["nu13"] * sig0 / E]
    else:
        eps[:3] = [-c["nu12"] * c["E2"] / c["E1"] * sig0 / E, sig0 / E, -c["nu23"] * sig0 / E]
    s = material_response(props, eps)
    expect = np.zeros(6)
    expect[axis] = sig0
    assert np.allclose(s, expect, rtol=0, atol=RTOL * sig0)
    # uniaxial strain: stress column of the closed-form stiffness
    e = np.zeros(6)
    e[axis] = 1e-3
    s = material_response(props, e)
    C = closed_form_C(c)
    assert np.allclose(s, C[:, axis] * 1e-3, rtol=RTOL, atol=RTOL * abs(C[axis, axis]) * 1e-3)
    # the same through the large-deformation entry (diagonal F: R = I, U = F exactly)
    sig = np.zeros(6)
    F = np.eye(3)
    F[axis, axis] += 1e-3
    if kind == "fibre":
        fibre_update(F, np.zeros(2), props, sig)
    else:
        ehm_update(F, np.zeros(2), props, sig)
    assert np.allclose(sig, C[:, axis] * 1e-3, rtol=RTOL, atol=RTOL * abs(C[axis, axis]) * 1e-3)
    sig2 = np.zeros(6)
    if kind == "ehm":
        ehm_stress_material(e, props, sig2)
        assert np.allclose(sig2, s, rtol=0, atol=0)


@pytest.mark.parametrize("damaged", [False, True])
def test_simple_shear_12_and_23(damaged):
    props = P.fibre_props()
    st = np.array([1.0, 1.0]) if damaged else np.zeros(2)
    g = 2e-3
    G12 = FIB["G12_GPa"] * GPa * ((1 - D1) * (1 - D2) if damaged else 1.0)
    G23 = FIB["G23_GPa"] * GPa * ((1 - D2) * (1 - D3) if damaged else 1.0)
    if damaged:
        # the figure: G12 becomes 0.12 x 28 GPa
        assert G12 == pytest.approx(0.12 * 28e9, rel=1e-15)
    for k, G in ((3, G12), (4, G23)):
        e = np.zeros(6)
        e[k] = g
        s = material_response(props, e, st.copy())
        expect = np.zeros(6)
        expect[k] = G * g
        assert np.allclose(s, expect, rtol=0, atol=RTOL * G * g)
    # finite simple shear through F (x-y plane, fibre along x), F = I + γ e1⊗e2, against
    # the closed form U = [[2, γ], [γ, 2 + γ²]]/√(4 + γ²), R = F U⁻¹, σ = R C(U − I) Rᵀ:
    # independent of the package's polar decomposition; 1e-12 of τ is round-off
    Cc = closed_form_C(consts(FIB, D1, D2, D3) if damaged else consts(FIB))
    for gg in (1e-2, 1e-1):
        F = np.eye(3)
        F[0, 1] = gg
        sig = np.zeros(6)
        fibre_update(F, st.copy(), props, sig)
        U = np.eye(3)
        U[:2, :2] = np.array([[2, gg], [gg, 2 + gg**2]]) / math.sqrt(4 + gg**2)
        R = F @ np.linalg.inv(U)
        e = np.array([U[0, 0] - 1, U[1, 1] - 1, 0, 2 * U[0, 1], 0, 0])
        s = Cc @ e
        Sh = np.array([[s[0], s[3], 0], [s[3], s[1], 0], [0, 0, s[2]]])
        Sg = R @ Sh @ R.T
        expect = np.array([Sg[0, 0], Sg[1, 1], Sg[2, 2], Sg[0, 1], 0, 0])
        assert np.allclose(sig, expect, rtol=0, atol=1e-12 * abs(expect).max())
        # and its small-γ limit: τ = G12 γ up to O(γ²)
        # (τ/(Gγ) − 1 = γ²[(C11 + 3C22 − 4C12)/(16 G12) − 5/8] + O(γ⁴))
        c2 = (Cc[0, 0] + 3 * Cc[1, 1] - 4 * Cc[0, 1]) / (16 * G12) - 5 / 8
        assert sig[3] / (G12 * gg) - 1 == pytest.approx(c2 * gg**2, rel=0.02)


@pytest.mark.parametrize("theta_deg", [30.0, 45.0])
@pytest.mark.parametrize("tab,kind", [(FIB, "fibre"), (EHM, "ehm")])
def test_off_axis_modulus(theta_deg, tab, kind):
    th = math.radians(theta_deg)
    props = (P.fibre_props(fibre_angle_deg=theta_deg) if kind == "fibre"
             else P.ehm_props(fibre_angle_deg=theta_deg))
    c = consts(tab)
    cc, ss = math.cos(th), math.sin(th)
    inv_E = cc**4 / c["E1"] + (1 / c["G12"] - 2 * c["nu12"] / c["E1"]) * ss**2 * cc**2 + ss**4 / c["E2"]
    Cg = probe_global_stiffness(props)
    Sg = np.linalg.inv(Cg)
    # inversion of the probed 6x6 (condition ~1e3): 1e-10 relative covers its round-off
    assert Sg[0, 0] == pytest.approx(inv_E, rel=1e-10)
    # and the kernel, given that strain, returns a uniaxial global stress
    sig0 = 5e7
    e = Sg[:, 0] * sig0
    F = np.eye(3) + np.array([[e[0], e[3] / 2, e[5] / 2], [e[3] / 2, e[1], e[4] / 2],
                              [e[5] / 2, e[4] / 2, e[2]]])
    sig = np.zeros(6)
    fibre_update(F, np.zeros(2), props, sig)
    expect = np.zeros(6)
    expect[0] = sig0
    assert np.allclose(sig, expect, rtol=0, atol=1e-9 * sig0)


@pytest.mark.parametrize("damaged", [False, True])
def test_stiffness_symmetric_positive_definite(damaged):
    for props in (P.fibre_props(), P.ehm_props(), P.fibre_props(fibre_angle_deg=135.0)):
        st = np.array([1.0, 1.0]) if damaged else np.zeros(2)
        C = probe_global_stiffness(props, state=st)
        assert np.allclose(C, C.T, rtol=0, atol=RTOL * np.abs(C).max())
        assert np.linalg.eigvalsh(0.5 * (C + C.T)).min() > 0


def test_eq3_and_degraded_constants_after_damage():
    props = P.fibre_props()
    C = probe_global_stiffness(props, state=np.array([1.0, 1.0]))
    k = engineering_constants(C)
    c = consts(FIB, D1, D2, D3)
    ds = {"E1": c["E1"], "E2": c["E2"], "E3": c["E3"], "G12": c["G12"], "G23": c["G23"],
          "G13": c["G13"]}
    for name, v in ds.items():
        assert k[name] == pytest.approx(v, rel=1e-10)
    # every Poisson ratio as the paper degrades it: ν_ij = ν_ij^DS (1 - d_i)
    E_ds = [FIB["E1_GPa"], FIB["E2_GPa"], FIB["E2_GPa"]]
    nu_ds = {(1, 2): FIB["nu12"], (1, 3): FIB["nu12"], (2, 3): FIB["nu23"]}
    d = [D1, D2, D3]
    for (i, j), v in list(nu_ds.items()):
        nu_ds[(j, i)] = v * E_ds[j - 1] / E_ds[i - 1]      # intact reciprocity
    for (i, j), v in nu_ds.items():
        assert k[f"nu{i}{j}"] == pytest.approx(v * (1 - d[i - 1]), rel=1e-10)
    # Eq. 3 for the damaged material
    for i in range(1, 4):
        for j in range(1, 4):
            if i != j:
                assert k[f"nu{i}{j}"] / k[f"E{i}"] == pytest.approx(k[f"nu{j}{i}"] / k[f"E{j}"],
                                                                    rel=1e-10)
    # and the damaged stiffness is the closed form with these constants
    assert np.allclose(C, closed_form_C(c), rtol=0, atol=1e-10 * np.abs(C).max())


def _uniaxial_1_strain(sig0):
    c = consts(FIB)
    return np.array([sig0 / c["E1"], -c["nu12"] * sig0 / c["E1"], -c["nu13"] * sig0 / c["E1"],
                     0, 0, 0])


@pytest.mark.parametrize("mode", ["sph", "fem"])
def test_fibre_criterion_tension_and_compression(mode):
    props = P.fibre_props(mode=mode)
    Xt, Xc = FIB["Xt_GPa"] * GPa, FIB["Xc_GPa"] * GPa
    # 1e-9 relative either side of the strength: far above the 1e-15 round-off of σ = Cε,
    # far below any physical margin
    for target, fires in ((Xt * (1 - 1e-9), False), (Xt * (1 + 1e-9), True),
                          (-Xc * (1 - 1e-9), False), (-Xc * (1 + 1e-9), True)):
        st = np.zeros(2)
        e = _uniaxial_1_strain(target)
        s = material_response(props, e, st)
        assert bool(st[1]) is fires
        assert bool(st[0]) is (fires and mode == "sph")
        if not fires:
            assert s[0] == pytest.approx(target, rel=1e-12)
    # loaded past Xt, held: C(d):ε on the same increment (SPH) and on the next one
    st = np.zeros(2)
    e = _uniaxial_1_strain(1.01 * Xt)
    Cd = closed_form_C(consts(FIB, D1, D2, D3))
    C0 = closed_form_C(consts(FIB))
    first = material_response(props, e, st)       # the increment that fires
    if mode == "sph":                             # the stress drops at once
        assert np.allclose(first, Cd @ e, rtol=0, atol=1e-12 * abs(Cd @ e).max())
    for _ in range(2):
        s = material_response(props, e, st)
        if mode == "sph":
            assert np.allclose(s, Cd @ e, rtol=0, atol=1e-12 * abs(Cd @ e).max())
        else:
            assert np.allclose(s, C0 @ e, rtol=0, atol=1e-12 * abs(C0 @ e).max())
    # released energy ½ ε:(C0 − Cd):ε, booked once
    st = np.zeros(2)
    sig = np.zeros(6)
    w = fibre_stress_material(e, st, props, sig)
    w_expect = 0.5 * e @ (C0 - Cd) @ e if mode == "sph" else 0.0
    assert w == pytest.approx(w_expect, rel=1e-12, abs=0.0)
    assert fibre_stress_material(e, st, props, sig) == 0.0


def test_principal_extremes_match_eigvalsh():
    rng = np.random.default_rng(3)
    for _ in range(200):
        s = rng.normal(size=6) * 1e8
        A = np.array([[s[0], s[3], s[5]], [s[3], s[1], s[4]], [s[5], s[4], s[2]]])
        w = np.linalg.eigvalsh(A)
        mx, mn = principal_extremes(s)
        # trigonometric cubic: accurate to ~1e-12 of the norm for distinct roots
        assert mx == pytest.approx(w[-1], abs=1e-10 * np.abs(w).max())
        assert mn == pytest.approx(w[0], abs=1e-10 * np.abs(w).max())


def test_polar_decomposition_random():
    rng = np.random.default_rng(7)
    R, U = np.zeros((3, 3)), np.zeros((3, 3))
    for _ in range(200):
        F = np.eye(3) + 0.6 * rng.normal(size=(3, 3))
        if np.linalg.det(F) <= 0:
            assert not polar_decomposition(F, R, U)
            continue
        assert polar_decomposition(F, R, U)
        # Newton to 1e-11 on the step, quadratic: product and orthogonality to ~1e-14
        assert np.abs(R @ U - F).max() < 1e-12 * np.abs(F).max()
        assert np.abs(R.T @ R - np.eye(3)).max() < 1e-13
        assert np.linalg.det(R) > 0
        assert np.allclose(U, U.T, atol=0) and np.linalg.eigvalsh(U).min() > 0


def _axis_rotation(axis, ang):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * K @ K


@pytest.mark.parametrize("axis", [(0, 0, 1), (1, 1, 1)])
def test_prestressed_fibre_rotated_90_in_1deg_steps(axis):
    theta = 30.0
    props = P.fibre_props(fibre_angle_deg=theta)
    a0 = np.array([math.cos(math.radians(theta)), math.sin(math.radians(theta)), 0.0])
    Q0 = props[:9].reshape(3, 3)
    # pre-stress coaxial with the fibre frame: ε̂ = diag(2e-3, -4e-4, -3e-4)
    eh = np.diag([2e-3, -4e-4, -3e-4])
    U0 = np.eye(3) + Q0 @ eh @ Q0.T
    st = np.zeros(2)
    sig0 = np.zeros(6)
    fibre_update(U0, st, props, sig0)
    S0 = np.array([[sig0[0], sig0[3], sig0[5]], [sig0[3], sig0[1], sig0[4]],
                   [sig0[5], sig0[4], sig0[2]]])
    # matrix (incremental law) pre-stressed elastically, carried along the same history
    mp = P.matrix_props()
    shat, mst, msig = np.zeros(6), np.zeros(4), np.zeros(6)
    Um = np.eye(3) + np.diag([4e-3, -1e-3, 5e-4])   # below yield (σ_vm ~ 15 MPa)
    matrix_update(np.eye(3), Um, shat, mst, mp, msig)
    M0 = np.array([[msig[0], msig[3], msig[5]], [msig[3], msig[1], msig[4]],
                   [msig[5], msig[4], msig[2]]])
    F_old_m = Um.copy()
    sig = np.zeros(6)
    for n in range(1, 91):
        Rn = _axis_rotation(axis, math.radians(n))
        F = Rn @ U0
        fibre_update(F, st, props, sig)
        Fm = Rn @ Um
        matrix_update(F_old_m, Fm, shat, mst, mp, msig)
        F_old_m = Fm
    R90 = _axis_rotation(axis, math.pi / 2)
    expect = R90 @ S0 @ R90.T
    got = np.array([[sig[0], sig[3], sig[5]], [sig[3], sig[1], sig[4]], [sig[5], sig[4], sig[2]]])
    assert np.abs(got - expect).max() < 1e-6 * np.abs(S0).max()
    got_m = np.array([[msig[0], msig[3], msig[5]], [msig[3], msig[1], msig[4]],
                      [msig[5], msig[4], msig[2]]])
    assert np.abs(got_m - R90 @ M0 @ R90.T).max() < 1e-6 * np.abs(M0).max()
    # a small stretch along the rotated fibre axis a = R a0 in the current configuration:
    # F' = (I + δ a⊗a) F. With the coaxial pre-strain this adds δ(1 + ε̂11) to the
    # fibre-frame strain ε̂11 and nothing else, so Δσ_aa = C11·Δε̂11 (C11 of Table 1).
    a = R90 @ a0
    delta = 1e-6
    F = R90 @ U0
    F2 = (np.eye(3) + delta * np.outer(a, a)) @ F
    sig2 = np.zeros(6)
    fibre_update(F2, st, props, sig2)
    got2 = np.array([[sig2[0], sig2[3], sig2[5]], [sig2[3], sig2[1], sig2[4]],
                     [sig2[5], sig2[4], sig2[2]]])
    dsig = got2 - got
    C11 = closed_form_C(consts(FIB))[0, 0]
    de = delta * (1 + eh[0, 0])
    assert a @ dsig @ a == pytest.approx(C11 * de, rel=1e-6)
    # and the rotated frame also gives the transverse response C12·Δε̂11
    b = R90 @ Q0[:, 1]
    C12 = closed_form_C(consts(FIB))[0, 1]
    assert b @ dsig @ b == pytest.approx(C12 * de, rel=1e-6)
    eps = np.zeros(6)
    fibre_material_strain(F2, props, eps)
    assert eps[0] == pytest.approx(eh[0, 0] + de, rel=1e-9)


@pytest.mark.parametrize("theta", [0.0, 30.0, 45.0, 90.0, 135.0, 170.0])
def test_in_plane_shear_modulus_is_the_rotated_stiffness(theta):
    # the closed-form C̄66 against the 4th-order material-frame stiffness rotated about z by θ
    # (C'_xyxy, tensor components): two independent routes, round-off ~1e-15 of C11
    C6 = closed_form_C(consts(FIB))
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))      # Voigt 11 22 33 12 23 13
    C4 = np.zeros((3, 3, 3, 3))
    for a, (i, j) in enumerate(pairs):
        for b, (k, l) in enumerate(pairs):
            for p_, q in {(i, j), (j, i)}:
                for r, t in {(k, l), (l, k)}:
                    C4[p_, q, r, t] = C6[a, b]
    c, s_ = math.cos(math.radians(theta)), math.sin(math.radians(theta))
    R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    Cg = np.einsum("ai,bj,ck,dl,ijkl->abcd", R, R, R, R, C4)
    fp = P.fibre_props(fibre_angle_deg=theta)
    assert P.in_plane_shear_modulus(fp) == pytest.approx(Cg[0, 1, 0, 1], rel=1e-12)
    if theta in (0.0, 90.0):
        assert P.in_plane_shear_modulus(fp) == pytest.approx(FIB["G12_GPa"] * 1e9, rel=1e-12)


def test_p_wave_moduli():
    # isotropic constants through the orthotropic path: M = λ + 2μ in every direction
    E, nu = 70e9, 0.3
    iso = P.orthotropic_props(E1_GPa=70, E2_GPa=70, nu12=nu, nu23=nu, G12_GPa=70 / 2.6,
                              G23_GPa=70 / 2.6)
    M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    assert P.orthotropic_p_wave_modulus(iso) == pytest.approx(M, rel=1e-12)
    fp = P.fibre_props(fibre_angle_deg=45.0)
    C11 = closed_form_C(consts(FIB))[0, 0]
    Mf = P.orthotropic_p_wave_modulus(fp)
    # the fibre's stiffest longitudinal direction is its axis: M = C11 (sampled sphere
    # includes the axes, so the max is not below C11 and nothing beats it)
    assert Mf == pytest.approx(C11, rel=1e-12)
    assert P.matrix_p_wave_modulus(P.matrix_props()) == pytest.approx(
        2.96e9 * 0.6 / (1.4 * 0.2), rel=1e-12)
    assert P.wave_speed(Mf, data.FIBRE_DENSITY_KG_PER_M3) == pytest.approx(
        math.sqrt(C11 / 1780.0), rel=1e-15)


def test_rotation_z_helper_and_frames():
    Q = P.fibre_props(fibre_angle_deg=90.0)[:9].reshape(3, 3)
    assert np.allclose(Q, rotation_z(math.pi / 2), atol=1e-15)
    with pytest.raises(ValueError):
        P.fibre_props(frame=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError):
        P.fibre_props(mode="abaqus")


def test_fibre_elastic_energy_closed_form():
    from cfrpcut.materials.fibre import fibre_elastic_energy
    props = P.fibre_props()
    C0 = closed_form_C(consts(FIB))
    Cd = closed_form_C(consts(FIB, D1, D2, D3))
    F = np.diag([1.002, 0.9995, 1.0])
    e = np.array([0.002, -0.0005, 0, 0, 0, 0])
    assert fibre_elastic_energy(F, np.zeros(2), props) == pytest.approx(0.5 * e @ C0 @ e, rel=1e-12)
    assert fibre_elastic_energy(F, np.ones(2), props) == pytest.approx(0.5 * e @ Cd @ e, rel=1e-12)


def test_plane_strain_F_is_3d_with_eps33_zero():
    from cfrpcut.materials.kinematics import plane_strain_F
    F3 = np.full((3, 3), 7.0)
    plane_strain_F(np.array([[1.01, 0.02], [-0.01, 0.99]]), F3)
    assert np.array_equal(F3, np.array([[1.01, 0.02, 0], [-0.01, 0.99, 0], [0, 0, 1.0]]))
    # the plane fast path and the general Newton path agree (perturb out of plane by 0)
    props = P.fibre_props(fibre_angle_deg=45.0)
    s_plane = np.zeros(6)
    fibre_update(F3, np.zeros(2), props, s_plane)
    F3b = F3.copy()
    F3b[0, 2] = 1e-300            # forces the 3D iteration, same F to round-off
    s_3d = np.zeros(6)
    fibre_update(F3b, np.zeros(2), props, s_3d)
    assert np.allclose(s_plane, s_3d, rtol=0, atol=1e-12 * abs(s_plane).max())
    assert s_plane[4] == 0 and s_plane[5] == 0 and s_plane[2] != 0


def test_voigt_helpers_against_numpy():
    from cfrpcut.materials.voigt import (rotate_voigt, strain_to_tensor, stress_to_tensor,
                                         tensor_to_strain, tensor_to_stress, von_mises)
    rng = np.random.default_rng(11)
    s = rng.normal(size=6)
    A, B = np.zeros((3, 3)), np.zeros((3, 3))
    stress_to_tensor(s, A)
    strain_to_tensor(s, B)
    assert A[0, 1] == s[3] and B[0, 1] == 0.5 * s[3] and A[1, 2] == s[4] and A[0, 2] == s[5]
    back = np.zeros(6)
    tensor_to_stress(A, back)
    assert np.array_equal(back, s)
    tensor_to_strain(B, back)
    assert np.allclose(back, s, rtol=0, atol=1e-15)
    Q = _axis_rotation((1, 2, 3), 0.7)
    for strain, T in ((False, A), (True, B)):
        for inverse in (False, True):
            out = np.zeros(6)
            rotate_voigt(Q, s, out, strain, inverse)
            M = Q.T @ T @ Q if inverse else Q @ T @ Q.T
            ref = np.zeros(6)
            (tensor_to_strain if strain else tensor_to_stress)(M, ref)
            assert np.allclose(out, ref, rtol=0, atol=1e-14)
    # von Mises of a pure shear τ is √3 τ; of uniaxial σ is σ
    assert von_mises(np.array([0, 0, 0, 2.0, 0, 0])) == pytest.approx(2 * math.sqrt(3), rel=1e-15)
    assert von_mises(np.array([5.0, 0, 0, 0, 0, 0])) == 5.0


def test_polar_of_out_of_plane_half_turn():
    # a 180° turn about x has F33 < 0 with a plane-looking F: must take the general path
    R, U = np.zeros((3, 3)), np.zeros((3, 3))
    F = np.diag([1.0, -1.0, -1.0]) @ np.diag([1.01, 0.99, 1.02])
    assert polar_decomposition(F, R, U)
    assert np.allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-13)
    assert np.allclose(U, np.diag([1.01, 0.99, 1.02]), atol=1e-13)


def test_principal_extremes_tiny_and_huge_magnitudes():
    # found by hypothesis: a subnormal out-of-plane shear made p³ underflow to 0
    for scale in (1e-160, 1e-300, 1.0, 1e150):
        s = np.array([0.0, 0.0, 0.0, 0.0, 3.0, 0.0]) * scale
        mx, mn = principal_extremes(s)
        assert mx == pytest.approx(3.0 * scale, rel=1e-12)
        assert mn == pytest.approx(-3.0 * scale, rel=1e-12)


def test_plane_entry_points_equal_3d_with_plane_F():
    """The (2,2)-F entries (SPH/FEM 2D store F as (n, 2, 2)) are the 3D law with F33 = 1."""
    from cfrpcut.materials.ehm import ehm_update_plane
    from cfrpcut.materials.fibre import fibre_update_plane
    from cfrpcut.materials.matrix import matrix_update_plane
    rng = np.random.default_rng(5)
    fp, ep, mp = P.fibre_props(fibre_angle_deg=135.0), P.ehm_props(fibre_angle_deg=135.0), P.matrix_props()
    for _ in range(20):
        F2o = np.eye(2) + 0.02 * rng.normal(size=(2, 2))
        F2 = F2o + 0.01 * rng.normal(size=(2, 2))
        F3o, F3 = np.eye(3), np.eye(3)
        F3o[:2, :2], F3[:2, :2] = F2o, F2
        for upd3, upd2, props in ((fibre_update, fibre_update_plane, fp),
                                  (ehm_update, ehm_update_plane, ep)):
            s3, s2, st3, st2 = np.zeros(6), np.zeros(6), np.zeros(2), np.zeros(2)
            r3, r2 = upd3(F3, st3, props, s3), upd2(F2, st2, props, s2)
            assert r3 == r2 and np.array_equal(s3, s2) and np.array_equal(st3, st2)
        a = [np.zeros(6), np.zeros(4), np.zeros(6)]
        b = [np.zeros(6), np.zeros(4), np.zeros(6)]
        a[0][:] = b[0][:] = 5e7 * rng.normal(size=6)
        ra = matrix_update(F3o, F3, a[0], a[1], mp, a[2])
        rb = matrix_update_plane(F2o, F2, b[0], b[1], mp, b[2])
        # the matrix's plane entry is a z-rotation specialisation of the same formulas (other
        # operation order): equal to round-off, 1e-12 of the 5e7 Pa stress scale (one step)
        assert ra[0] == rb[0] and abs(ra[1] - rb[1]) <= 1e-12 * max(abs(ra[1]), 1.0)
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * 5e7)
