"""Epoxy matrix: elasticity, exact radial return on the table, Eq. 1 damage, FEM flag."""

import numpy as np
import pytest

from cfrpcut.materials import data
from cfrpcut.materials import props as P
from cfrpcut.materials.matrix import flow_stress, matrix_stress_update, matrix_update
from cfrpcut.materials.voigt import von_mises

E = data.MATRIX["E_GPa"] * 1e9
NU = data.MATRIX["nu"]
G = E / (2 * (1 + NU))
LAM = E * NU / ((1 + NU) * (1 - 2 * NU))
TABLE = data.matrix_hardening_table()
SIG_ULT = data.MATRIX_ULTIMATE_MPA * 1e6
D = data.SPH_DAMAGE["D"]


def run_path(props, increments):
    """Drive the small-strain kernel; returns per-increment (sigma, state, dwp, dwd)."""
    sbar, st, sig = np.zeros(6), np.zeros(4), np.zeros(6)
    out = []
    for de in increments:
        dwp, dwd = matrix_stress_update(sbar, st, np.asarray(de, float), props, sig)
        out.append((sig.copy(), sbar.copy(), st.copy(), dwp, dwd))
    return out


def test_elastic_uniaxial_stress_strain_and_shear():
    props = P.matrix_props()
    e = 1e-3                       # σ = 2.96 MPa, far below the 74.7 MPa yield
    # uniaxial stress: lateral strains -ν e  ->  σ11 = E e, others 0 (round-off 1e-12)
    [(s, *_)] = run_path(props, [[e, -NU * e, -NU * e, 0, 0, 0]])
    assert s[0] == pytest.approx(E * e, rel=1e-12)
    assert np.abs(s[1:]).max() < 1e-12 * E * e
    # uniaxial strain: σ11 = (λ + 2G) e, σ22 = σ33 = λ e
    [(s, *_)] = run_path(props, [[e, 0, 0, 0, 0, 0]])
    assert s[0] == pytest.approx((LAM + 2 * G) * e, rel=1e-12)
    assert s[1] == pytest.approx(LAM * e, rel=1e-12) and s[2] == pytest.approx(LAM * e, rel=1e-12)
    # simple shear (engineering γ): τ = G γ in each plane
    for k in (3, 4, 5):
        de = np.zeros(6)
        de[k] = 2e-3
        [(s, *_)] = run_path(props, [de])
        assert s[k] == pytest.approx(G * 2e-3, rel=1e-12)


def _isochoric_axial(total, n):
    """Increments of the isochoric uniaxial path ε = e(1, -1/2, -1/2): radial in deviator
    space, J2 response identical to uniaxial stress (pressure-insensitive)."""
    de = total / n
    return [[de, -de / 2, -de / 2, 0, 0, 0]] * n


def test_hardening_table_reproduced_exactly_at_table_points():
    props = P.matrix_props(mode="fem")
    for eps_k, s_mpa in TABLE:
        s_k = s_mpa * 1e6
        # closed form of the isochoric path: axial strain = ε̄pl + σ/(3G)
        target = eps_k + s_k / (3 * G)
        for n in (1, 7):           # exact for any increment size (piecewise-linear table)
            res = run_path(props, _isochoric_axial(target, n))
            sig, sbar, st, *_ = res[-1]
            # exact return: only the round-off of summing n increments (~1e-15) remains
            assert von_mises(sig) == pytest.approx(s_k, rel=1e-12)
            assert st[0] == pytest.approx(eps_k, abs=1e-12)
            assert flow_stress(eps_k, props) == pytest.approx(s_k, rel=1e-15)


def test_damage_onset_at_032_and_fem_flag_same_increment():
    sph = P.matrix_props(mode="sph")
    fem = P.matrix_props(mode="fem")
    n = 400
    incs = _isochoric_axial(0.5 + SIG_ULT / (3 * G), n)
    rs = run_path(sph, incs)
    rf = run_path(fem, incs)
    eps = np.array([r[2][0] for r in rs])
    omega = np.array([r[2][1] for r in rs])
    k = int(np.argmax(omega >= 1.0))
    assert omega[k] >= 1.0 and omega[k - 1] < 1.0
    # ω_D = ∫dε̄pl/0.32 (Eq. 1): equals ε̄pl/0.32 to summation round-off
    assert np.allclose(omega, eps / 0.32, rtol=1e-12, atol=1e-15)
    assert eps[k - 1] < 0.32 <= eps[k]
    dmg = np.array([r[2][2] for r in rs])
    assert not dmg[:k].any() and dmg[k:].all()
    # the stress falls to (1 − D) σ̄ at that very increment; σ̄ = σ_ult on the flat part
    sig, sbar = rs[k][0], rs[k][1]
    assert np.allclose(sig, (1 - D) * sbar, rtol=0, atol=1e-15 * SIG_ULT)
    assert von_mises(sbar) == pytest.approx(SIG_ULT, rel=1e-12)
    assert von_mises(rs[k - 1][0]) == pytest.approx(flow_stress(eps[k - 1], sph), rel=1e-12)
    # released energy D·W̄e, W̄e = σ̄_vm²/(6G) for this isochoric (pressure-free) state
    p = sbar[:3].mean()
    assert abs(p) < 1e-9 * SIG_ULT
    assert rs[k][4] == pytest.approx(D * SIG_ULT**2 / (6 * G), rel=1e-10)
    assert sum(r[4] for r in rs) == rs[k][4]            # booked once
    # FEM: no degradation, failure flag at the same increment
    failed = np.array([r[2][3] for r in rf])
    assert not failed[:k].any() and failed[k:].all()
    assert np.allclose(rf[k][0], rf[k][1], atol=0)       # FEM stress is the intact one
    # plastic dissipation: backward-Euler σ_y Δε̄pl, (1 − D)-scaled after damage
    dwp = np.array([r[3] for r in rs])
    assert (dwp >= 0).all()
    assert dwp[k + 5] == pytest.approx((1 - D) * SIG_ULT * (eps[k + 5] - eps[k + 4]), rel=1e-12)


def test_large_plastic_strain_after_damage():
    sph = P.matrix_props(mode="sph")
    res = run_path(sph, _isochoric_axial(1.0 + SIG_ULT / (3 * G), 50))
    sig, sbar, st, *_ = res[-1]
    assert st[0] == pytest.approx(1.0, abs=1e-12)
    assert von_mises(sbar) == pytest.approx(SIG_ULT, rel=1e-12)
    assert von_mises(sig) == pytest.approx((1 - D) * SIG_ULT, rel=1e-12)   # 0.2 σ_ult


def test_unloading_is_elastic_and_reloading_yields_at_current_flow_stress():
    props = P.matrix_props()
    incs = _isochoric_axial(0.05, 10)
    back = [[-x for x in incs[0]]] * 3
    res = run_path(props, incs + back)
    eps_peak = res[9][2][0]
    assert res[-1][2][0] == eps_peak                    # no plastic flow on unloading
    ds = res[-1][0][0] - res[9][0][0]
    # elastic unloading of the isochoric path: Δσ11 = 2G·Δε11 (no pressure change)
    assert ds == pytest.approx(-2 * G * 3 * incs[0][0], rel=1e-10)
    assert von_mises(res[-1][0]) < flow_stress(eps_peak, props)


def test_large_deformation_entry_matches_small_strain_on_coaxial_path():
    """F = diag stretches applied in small steps: the unrotated midpoint increment of a
    diagonal F is Δε_ii = ΔF_ii/F_mid,ii (log-strain rate), no rotation; the Cauchy stress
    must equal the small-strain kernel driven by the same increments."""
    props = P.matrix_props()
    shat, st, sig = np.zeros(6), np.zeros(4), np.zeros(6)
    sbar2, st2, sig2 = np.zeros(6), np.zeros(4), np.zeros(6)
    F_old = np.eye(3)
    for k in range(1, 41):
        lam = 1 + 0.004 * k
        F = np.diag([lam, lam**-0.5, lam**-0.5])
        ok, dwp, dwd = matrix_update(F_old, F, shat, st, props, sig)
        assert ok
        de = np.array([(F[i, i] - F_old[i, i]) / (0.5 * (F[i, i] + F_old[i, i])) for i in range(3)]
                      + [0, 0, 0])
        matrix_stress_update(sbar2, st2, de, props, sig2)
        F_old = F
    assert np.allclose(sig, sig2, rtol=0, atol=1e-12 * SIG_ULT)
    assert st[0] > 0.05 and st[0] == pytest.approx(st2[0], rel=1e-12)


def test_hardening_table_validation():
    with pytest.raises(ValueError):
        P.matrix_props(hardening=[(0.0, 74.7), (0.1, 74.7)])        # not strictly increasing
    with pytest.raises(ValueError):
        P.matrix_props(hardening=[(0.01, 74.7), (0.1, 80.0)])       # must start at 0
    with pytest.raises(ValueError):
        P.matrix_props(mode="explicit")


def test_energy_balance_through_damage():
    """Work of the stress = stored elastic + plastic dissipation + damage release.

    The discrete terms are those of the backward-Euler return: the balance residual of a
    trapezoidal work sum is O(Δ) per unit path, so it must halve when the step halves
    (first order) and be < 1 % of the work at 2000 steps."""
    from cfrpcut.materials.matrix import matrix_elastic_energy
    props = P.matrix_props(mode="sph")
    res = []
    for n in (1000, 2000):
        incs = _isochoric_axial(0.45, n)
        sbar, st, sig = np.zeros(6), np.zeros(4), np.zeros(6)
        work = wp = wd = 0.0
        old = np.zeros(6)
        for de in incs:
            de = np.asarray(de, float)
            dwp, dwd = matrix_stress_update(sbar, st, de, props, sig)
            eng = de.copy()          # Voigt strain (engineering shear) · stress
            work += 0.5 * (old + sig) @ eng
            old = sig.copy()
            wp += dwp
            wd += dwd
        assert st[2] == 1.0 and wd > 0
        we = matrix_elastic_energy(sbar, st, props)
        res.append(abs(work - (we + wp + wd)) / work)
    assert res[1] < 1e-2
    assert res[1] == pytest.approx(res[0] / 2, rel=0.1)


def test_elastic_energy_closed_form():
    from cfrpcut.materials.matrix import matrix_elastic_energy
    props = P.matrix_props()
    e = 1e-3
    [(s, sbar, st, *_)] = run_path(props, [[e, -NU * e, -NU * e, 0, 0, 0]])
    assert matrix_elastic_energy(sbar, st, props) == pytest.approx(0.5 * E * e * e, rel=1e-12)


@pytest.mark.parametrize("mode", ["sph", "fem"])
def test_plane_strain_entry_equals_the_3d_path(mode):
    """matrix_update_plane (the z-rotation specialisation) against matrix_update on the same
    F's embedded in 3D (F33 = 1): a random plane path of large rotations, stretch and shear,
    through yield and, in SPH mode, damage. The two evaluate the same formulas in another
    order, so they agree to round-off: 1e-9 of the stress scale (σ_ult ≈ 1e8 Pa, so ~0.1 Pa)
    over 400 increments, each of which compounds the previous stress."""
    from cfrpcut.materials.matrix import matrix_update_plane

    props = P.matrix_props(mode=mode)
    rng = np.random.default_rng(11)
    F2 = np.eye(2)
    s2, s3 = np.zeros(6), np.zeros(6)
    st2, st3 = np.zeros(P.MAT_NSTATE), np.zeros(P.MAT_NSTATE)
    sig2, sig3 = np.zeros(6), np.zeros(6)
    damaged = False
    for k in range(400):
        th = 0.02 * rng.normal()
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        F2n = rot @ (np.eye(2) + 0.004 * rng.normal(size=(2, 2)) + np.array([[0.0, 0.006], [0, 0]])) @ F2
        F3o, F3n = np.eye(3), np.eye(3)
        F3o[:2, :2], F3n[:2, :2] = F2, F2n
        ok2, wp2, wd2 = matrix_update_plane(F2, F2n, s2, st2, props, sig2)
        ok3, wp3, wd3 = matrix_update(F3o, F3n, s3, st3, props, sig3)
        assert ok2 and ok3
        np.testing.assert_allclose(sig2, sig3, rtol=0, atol=1e-9 * 1e8)
        np.testing.assert_allclose(st2, st3, rtol=1e-9, atol=1e-12)
        assert abs(wp2 - wp3) <= 1e-9 * max(abs(wp3), 1.0) and abs(wd2 - wd3) <= 1e-9 * max(abs(wd3), 1.0)
        damaged |= st2[2] > 0.5
        F2 = F2n
    assert st2[0] > 0.1                        # it yielded well into the table
    assert damaged == (mode == "sph")          # and, in SPH mode, degraded
    # an inverted step is refused by both, stress zeroed
    bad = np.array([[-1.0, 0.0], [0.0, 1.0]]) @ F2
    assert not matrix_update_plane(F2, bad, s2.copy(), st2.copy(), props, sig2)[0]
    assert np.all(sig2 == 0.0)
