"""Quasi-static flags and energy balance on synthetic histories with closed-form ratios."""

import numpy as np
import pytest

from cfrpcut.analysis.quasistatic import (
    energy_balance_error,
    energy_residual,
    ke_over_ie,
    ke_over_ie_share_above,
    quasi_static,
    viscous_ratio,
)


def history(viscous_rate=0.03, imbalance=0.0, suffix="_J_per_m", n=1001):
    """Steady cutting: tool work W = t; plastic 0.6 t, damage 0.1 t, elastic energy built over
    the first 20 % of the run, KE = ½ m v² reached over the first 1 %, viscous and friction
    take the rest. `imbalance` × t is missing from the stored/dissipated terms."""
    t = np.linspace(0.0, 1.0, n)
    w = t.copy()
    ke = 0.004 * np.minimum(t / 0.01, 1.0)
    elastic = 0.05 * np.minimum(t / 0.2, 1.0)
    plastic, damage = 0.6 * t, 0.1 * t
    internal = elastic + plastic + damage  # internal contains plastic and damage
    viscous = viscous_rate * t
    friction = w - ke - internal - viscous - imbalance * t
    h = {"time_s": t, "kinetic": ke, "internal": internal, "plastic": plastic, "damage": damage,
         "viscous": viscous, "friction": friction, "external_tool": w}
    return {(k + suffix if k != "time_s" else k): v for k, v in h.items()}, t


def test_balanced_history_has_zero_residual_and_known_ratios():
    h, t = history()
    assert np.max(np.abs(energy_residual(h))) < 1e-14
    start = int(np.searchsorted(t, 0.3))  # steady window from t = 0.3
    q = quasi_static(h, start)
    ie = 0.05 + 0.7 * t[start:]
    # KE/IE is largest where IE is smallest: the window's first sample
    assert q.ke_over_ie == pytest.approx(0.004 / ie[0], rel=1e-12)
    assert q.ke_over_ie_mean == pytest.approx(np.mean(0.004 / ie), rel=1e-12)
    assert q.ke_over_ie_share_above_limit == 0.0  # 0.004 / IE ≤ 0.004 / 0.26 < 0.05 everywhere
    assert q.viscous_ratio == pytest.approx(0.03 / 0.7, rel=1e-12)  # Δviscous / (Δplastic + Δdamage)
    assert q.energy_balance_error == pytest.approx(0.0, abs=1e-14)
    assert q.ke_ok and q.viscous_ok and q.quasi_static
    assert np.isnan(q.hourglass_ratio)  # no hourglass term in this history
    h["hourglass_J_per_m"] = 0.007 * t
    h["friction_J_per_m"] = h["friction_J_per_m"] - 0.007 * t  # keep the balance closed
    q = quasi_static(h, start)
    assert q.hourglass_ratio == pytest.approx(0.007 / 0.7, rel=1e-12)  # Δhourglass / ΔIE
    assert q.energy_balance_error == pytest.approx(0.0, abs=1e-14)


def test_start_up_samples_would_fail_ke_ratio():
    h, _ = history()
    # without the window the first samples (IE ≈ 0) dominate: KE/IE ≫ 5 %
    q = quasi_static(h, 0)
    assert q.ke_over_ie > 0.05 and not q.ke_ok and not q.quasi_static


def test_viscous_dissipation_over_5_percent_flagged():
    h, t = history(viscous_rate=0.04)
    q = quasi_static(h, int(np.searchsorted(t, 0.3)))
    assert q.viscous_ratio == pytest.approx(0.04 / 0.7, rel=1e-12)  # 5.7 %
    assert q.ke_ok and not q.viscous_ok and not q.quasi_static


def test_energy_balance_error_relative_to_external_work():
    h, t = history(imbalance=0.02)
    e_end, e_max = energy_balance_error(h)
    assert e_end == pytest.approx(0.02, rel=1e-9)
    assert e_max == pytest.approx(0.02, rel=1e-9)  # residual ∝ W: the same at every sample
    # the history's own residual column, when written, is the one used
    h["residual_J_per_m"] = 0.5 * energy_residual(h)
    assert energy_balance_error(h)[0] == pytest.approx(0.01, rel=1e-9)


def test_si_names_and_helpers():
    h, t = history(suffix="_J")
    assert quasi_static(h, 300).quasi_static
    assert ke_over_ie([1.0, 1.0], [0.0, 0.0]) == (float("inf"), float("inf"))
    # share above 5 %: ratios 0.1, 0.01, 0.2, 0.05 (not above), and one sample with IE = 0 left out
    ke, ie = [0.1, 0.01, 0.2, 0.05, 1.0], [1.0, 1.0, 1.0, 1.0, 0.0]
    assert ke_over_ie_share_above(ke, ie) == 0.5
    assert ke_over_ie_share_above(ke, ie, [False, True, True, True, True]) == pytest.approx(1 / 3)
    assert np.isnan(ke_over_ie_share_above([1.0], [0.0]))
    assert np.isnan(viscous_ratio([0.0, 0.0], [0.0, 0.0]))
    assert viscous_ratio([0.0, 1.0], [0.0, 0.0]) == float("inf")
    with pytest.raises(KeyError):
        quasi_static({"kinetic_J": np.ones(3)})


def test_a_nan_energy_sample_fails_the_ke_flag():
    # a NaN internal (or kinetic) energy in the window must not drop out of KE/IE: the max is
    # NaN and the flag fails (a broken history cannot pass as quasi-static)
    kmax, kmean = ke_over_ie([0.5, 0.01], [np.nan, 1.0])
    assert np.isnan(kmax) and np.isnan(kmean)
    assert np.isnan(ke_over_ie([np.nan, 0.01], [1.0, 1.0])[0])
    assert ke_over_ie([0.0, 0.01], [0.0, 1.0]) == (0.01, 0.01)  # IE = 0 (before contact) is skipped
    assert np.isnan(ke_over_ie_share_above([0.5, 0.01], [np.nan, 1.0]))
