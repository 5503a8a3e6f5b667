"""Cohesive interface: fracture energy, secant unloading, irreversibility, mixed-mode closed forms."""

import math

import numpy as np
import pytest

from cfrpcut.materials import data
from cfrpcut.materials import props as P
from cfrpcut.materials.cohesive import cohesive_update

L = 1e-6                                      # 1 µm element (the paper's mesh seed)
PROPS = P.cohesive_props(element_length_m=L)
K = data.INTERFACE_PENALTY_KAPPA * data.MATRIX["E_GPa"] * 1e9 / L
N = data.INTERFACE["normal_strength_MPa"] * 1e6
S = data.INTERFACE["shear_strength_MPa"] * 1e6
GC = data.INTERFACE["Gc_N_per_mm"] * 1e3     # 0.05 N/mm = 50 J/m² (data.md slip)


def drive(path, props=PROPS):
    st = np.zeros(3)
    t = np.zeros(3)
    out = []
    for dn, s1, s2 in path:
        dw = cohesive_update(dn, s1, s2, st, props, t)
        out.append((t.copy(), st.copy(), dw))
    return out


def work_of_tractions(path, res):
    """Trapezoidal ∫ t·dδ along the path: exact for the piecewise-linear law on steps that
    do not straddle a kink; the 1 % tolerance below covers the two kink steps."""
    w = 0.0
    prev_d, prev_t = np.zeros(3), np.zeros(3)
    for d, (t, *_r) in zip(path, res):
        d = np.asarray(d)
        w += 0.5 * (t + prev_t) @ (d - prev_d)
        prev_d, prev_t = d, t
    return w


def test_penalty_default_and_time_step_helper():
    assert PROPS[P.COH_K] == pytest.approx(K, rel=1e-15)
    # two nodal masses on a spring k = K·A under central differences: stable below
    # dt_crit = √(2m/k), unstable just above (closed form of the relative mode)
    m, A = 1.2e-15, L * L
    dt = P.cohesive_stable_dt(m, K, A)
    k = P.cohesive_node_stiffness(K, A)
    for fac, stable in ((0.99, True), (1.01, False)):
        x = np.array([1e-9, 0.0])
        v = np.zeros(2)
        h = fac * dt
        amp = 0.0
        for _ in range(400):
            f = np.array([-k * (x[0] - x[1]), k * (x[0] - x[1])])
            v += h * f / m
            x += h * v
            amp = max(amp, abs(x[0] - x[1]))
        assert bool(amp < 1e-7) is stable


@pytest.mark.parametrize("mode", ["I", "II", "II-2", "II-diag"])
def test_fracture_energy_pure_modes(mode):
    strength = N if mode == "I" else S
    df = 2 * GC / strength
    n = 2000
    s = np.linspace(0.0, 1.2 * df, n + 1)[1:]
    if mode == "I":
        path = [(x, 0.0, 0.0) for x in s]
    elif mode == "II":
        path = [(0.0, x, 0.0) for x in s]
    elif mode == "II-2":
        path = [(0.0, 0.0, -x) for x in s]
    else:
        path = [(0.0, x / math.sqrt(2), x / math.sqrt(2)) for x in s]
    res = drive(path)
    diss = res[-1][1][2]
    assert res[-1][1][0] == 1.0
    # the issue asks 1 %; the dissipation formula is exact for a fixed mode
    assert diss == pytest.approx(GC, rel=1e-2)
    assert diss == pytest.approx(GC, rel=1e-9)
    assert work_of_tractions(path, res) == pytest.approx(GC, rel=1e-2)
    # peak traction = strength, reached at δ0 = strength/K: never above it (roundoff), and the
    # first sample past δ0 lies within one step Δs of it on the linear softening branch, whose
    # traction falls by strength·Δs/(δf − δ0) per step (≈ 6e-4 here)
    peak = max(np.linalg.norm(r[0]) for r in res)
    assert peak <= strength * (1 + 1e-12)
    assert peak >= strength * (1 - (s[1] - s[0]) / (df - strength / K))


def test_secant_unloading_reloading_and_no_healing():
    d0, df = N / K, 2 * GC / N
    dm = d0 + 0.4 * (df - d0)
    up = [(x, 0.0, 0.0) for x in np.linspace(0, dm, 200)[1:]]
    down = [(x, 0.0, 0.0) for x in np.linspace(dm, 0.0, 50)[1:]]
    res = drive(up + down + up)
    d_peak = res[len(up) - 1][1][0]
    d_expect = df * (dm - d0) / (dm * (df - d0))
    assert d_peak == pytest.approx(d_expect, rel=1e-12)
    for (t, st, dw), (dn, _, _) in zip(res[len(up):len(up) + 2 * len(up) - 1], (down + up)):
        if dn <= dm * (1 - 1e-12):
            assert st[0] == d_peak and dw == 0.0                       # no healing, no dissipation
            assert t[0] == pytest.approx((1 - d_peak) * K * dn, rel=1e-12)  # secant
    # loading beyond the old maximum resumes the softening line
    more = drive(up + down + up + [(1.1 * dm, 0, 0)])
    t_last = more[-1][0][0]
    delta = 1.1 * dm
    assert t_last == pytest.approx(N * (df - delta) / (df - d0), rel=1e-10)
    # compression: penalty, no damage
    res = drive([(-5 * d0, 0, 0), (-50 * d0, 0, 0)])
    assert res[-1][1][0] == 0.0 and res[-1][0][0] == pytest.approx(-50 * d0 * K, rel=1e-15)
    # compression after damage is still carried fully (contact), shear by the secant
    res = drive(up + [(-d0, 0.5 * d0, 0.0)])
    assert res[-1][0][0] == pytest.approx(-K * d0, rel=1e-15)
    assert res[-1][1][0] == d_peak


@pytest.mark.parametrize("beta", [0.3, 1.0, 4.0])
@pytest.mark.parametrize("GIIc_ratio", [1.0, 2.5])
def test_mixed_mode_onset_and_final_opening(beta, GIIc_ratio):
    GIIc = GIIc_ratio * GC
    eta = data.INTERFACE_BK_EXPONENT
    props = P.cohesive_props(element_length_m=L, GIIc_N_per_mm=GIIc * 1e-3)
    # closed forms on the proportional path δs = β δn:
    # onset from (K δn/N)² + (K β δn/S)² = 1; δm0 = δn0 √(1 + β²)
    dn0 = 1.0 / math.sqrt((K / N) ** 2 + (K * beta / S) ** 2)
    dm0 = dn0 * math.sqrt(1 + beta**2)
    B = beta**2 / (1 + beta**2)                       # G_II/(G_I + G_II) for one K
    Gmix = GC + (GIIc - GC) * B**eta                  # Benzeggagh–Kenane
    dmf = 2 * Gmix / (K * dm0)                        # triangle area = Gmix

    def point(dm):
        dn = dm / math.sqrt(1 + beta**2)
        return (dn, beta * dn, 0.0)

    eps = 1e-9                                        # relative margin ≫ round-off (1e-16)
    r = drive([point(dm0 * (1 - eps))], props)
    assert r[-1][1][0] == 0.0
    r = drive([point(dm0 * (1 + eps))], props)
    assert 0.0 < r[-1][1][0] < 1e-8
    r = drive([point(dmf * (1 - eps))], props)
    assert r[-1][1][0] < 1.0
    r = drive([point(dmf * (1 + eps))], props)
    assert r[-1][1][0] == 1.0
    # and the whole proportional path dissipates Gmix (exact formula, 1e-9)
    path = [point(x) for x in np.linspace(0, 1.05 * dmf, 500)[1:]]
    res = drive(path, props)
    assert res[-1][1][2] == pytest.approx(Gmix, rel=1e-9)
    if GIIc_ratio == 1.0:
        # GIc = GIIc: BK reduces to the power law, Gmix = Gc whatever the mixity
        assert Gmix == GC


def test_stored_plus_dissipated_equals_work():
    from cfrpcut.materials.cohesive import cohesive_stored_energy
    d0, df = N / K, 2 * GC / N
    dm = d0 + 0.5 * (df - d0)
    # start the path exactly at the onset kink so every later step is on one linear branch
    path = [(x, 0.0, 0.0) for x in np.linspace(d0, dm, 300)]
    path += [(x, 0.0, 0.0) for x in np.linspace(dm, 0.3 * dm, 100)[1:]]
    res = drive(path)
    st = res[-1][1]
    w = work_of_tractions(path, res)
    stored = cohesive_stored_energy(path[-1][0], 0.0, 0.0, st, PROPS)
    # trapezoid exact on linear branches; the first step from 0 to δ0 is elastic and linear
    assert w == pytest.approx(stored + st[2], rel=1e-9)
