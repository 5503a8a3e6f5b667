"""Steady-window extraction on synthetic force histories with a known transient and mean."""

import math

import numpy as np
import pytest

from cfrpcut.analysis.steady import (
    block_means,
    default_transient_um,
    steadiness,
    steady_stats,
    steady_window_um,
)
from cfrpcut.scene.rules import period_along_cut_um


def ar1(n, rho, sigma, rng):
    """Stationary AR(1) noise with marginal std sigma and lag-1 correlation rho."""
    e = rng.standard_normal(n) * sigma * math.sqrt(1.0 - rho**2)
    out = np.empty(n)
    out[0] = rng.standard_normal() * sigma
    for i in range(1, n):
        out[i] = rho * out[i - 1] + e[i]
    return out


DEPTH_UM = 10.0
P0_UM = period_along_cut_um(0.0, 12.5)  # 30 µm: the 0° chip period
F0 = 0.050  # N/mm


def transient(x):
    # a chip forming over one depth of cut: overshoot to 3 F0 decaying away, gone by the window
    return np.where(x < DEPTH_UM, 2.0 * F0 * np.exp(-x / 3.0), 0.0)


def test_noisy_constant_mean_within_1_percent():
    rng = np.random.default_rng(1)
    x = np.arange(0.0, DEPTH_UM + 3 * P0_UM + 1e-9, 0.01)  # 0.01 µm samples
    noise = ar1(x.size, 0.9, 0.05 * F0, rng)  # 5 % correlated noise (τ_int = 19 samples)
    f = F0 + transient(x) + noise
    s = steady_stats(x, f, P0_UM, default_transient_um(DEPTH_UM))
    assert s.n_blocks == 3
    assert s.window_start_um >= DEPTH_UM
    # 1 % of F0 (the brief's tolerance) is > 4 standard errors of this noise: σ/√N_eff with
    # N_eff = N (1-ρ)/(1+ρ) ≈ 474 gives 0.23 %
    assert abs(s.mean / F0 - 1.0) < 0.01
    # the transient must be excluded: the mean over the whole run is off by more than 1 %
    assert abs(np.mean(f) / F0 - 1.0) > 0.01
    assert s.std == pytest.approx(0.05 * F0, rel=0.2)  # the spread is the noise's σ


def test_sawtooth_chip_cycle_mean_within_1_percent():
    # 0° chip cycle: load builds linearly then drops as the segment shears off; phase arbitrary
    x = np.linspace(0.0, 100.0, 7001)
    phase = ((x + 7.3) / P0_UM) % 1.0
    f = F0 * (1.0 + 0.8 * (phase - 0.5)) + transient(x)
    s = steady_stats(x, f, P0_UM, default_transient_um(DEPTH_UM))
    assert s.n_blocks == 3
    assert abs(s.mean / F0 - 1.0) < 0.01
    # every whole cycle has the same mean: the batch-means error is tiny (sampling of the jump)
    assert s.sem < 1e-3 * F0
    # the spread of a sawtooth of peak-to-peak 0.8 F0 is 0.8 F0 / √12
    assert s.std == pytest.approx(0.8 * F0 / math.sqrt(12.0), rel=0.02)
    # a window of 2.5 cycles (not whole blocks) would be biased by more than 1 %
    sel = x >= 100.0 - 2.5 * P0_UM
    assert abs(np.mean(f[sel]) / F0 - 1.0) > 0.01


def test_batch_means_error_matches_ar1_theory():
    rng = np.random.default_rng(7)
    rho, sigma = 0.95, 1.0
    x = np.linspace(0.0, 40 * 30.0, 24001)  # 40 blocks of 600 samples (τ_int = 39 samples)
    f = 5.0 + ar1(x.size, rho, sigma, rng)
    s = steady_stats(x, f, 30.0, 0.0)
    assert s.n_blocks == 40
    exact = sigma * math.sqrt((1 + rho) / (1 - rho) / x.size)  # std of the mean of AR(1)
    # 40 batch means: the se estimate scatters by 1/√(2·39) ≈ 11 %; 40 % is > 3.5 of that
    # (block-edge correlation adds a bias of ~τ/block ≈ 7 %)
    assert s.sem == pytest.approx(exact, rel=0.4)
    naive = np.std(f) / math.sqrt(x.size)
    assert s.sem > 3.0 * naive  # the naive iid error is √39 ≈ 6× too small


def test_block_means_exact_for_piecewise_linear_and_nonuniform_sampling():
    x = np.sort(np.concatenate([[0.0, 10.0], np.random.default_rng(3).uniform(0.0, 10.0, 50)]))
    f = 2.0 * x + 1.0
    # mean of a linear function over [a, b] is its value at the midpoint, exactly
    m = block_means(x, f, [1.0, 4.0, 9.5])
    assert m == pytest.approx([2.0 * 2.5 + 1.0, 2.0 * 6.75 + 1.0], rel=1e-12)
    # the solvers' /summary carries the window's block means, oldest first: 2 p-blocks of 4
    # ending at 10 are [2, 6] and [6, 10], means 9 and 17
    d = steady_stats(x, f, 4.0, 1.0).as_dict("Fc_", "_N_per_mm")
    assert d["Fc_block_means_N_per_mm"] == pytest.approx([9.0, 17.0], rel=1e-12)


def test_window_is_whole_blocks_ending_at_last_sample():
    x = np.linspace(0.0, 77.0, 100)
    start, end, n = steady_window_um(x, 30.0, 10.0)
    assert (start, end, n) == (pytest.approx(17.0), 77.0, 2)
    assert steady_window_um(x, 30.0, 50.0)[2] == 0
    s = steady_stats(x, np.ones_like(x), 30.0, 50.0)
    assert s.n_blocks == 0 and math.isnan(s.mean)


def test_steadiness_false_for_ramp_true_for_steady():
    rng = np.random.default_rng(5)
    x = np.linspace(0.0, DEPTH_UM + 2 * P0_UM + 5.0, 5001)
    ramp = F0 * x / x[-1]
    c = steadiness(x, ramp, P0_UM, DEPTH_UM)
    # the two block means of a ramp differ by p / (their mean position): ≈ 30/50 ≫ 10 %
    assert not c.steady and c.rel_diff > 0.3
    steady = F0 + transient(x) + ar1(x.size, 0.9, 0.05 * F0, rng)
    c = steadiness(x, steady, P0_UM, DEPTH_UM)
    assert c.steady and c.rel_diff < 0.02
    # a slow drift of 20 % per block is caught
    drift = F0 * (1.0 + 0.2 * x / P0_UM)
    assert not steadiness(x, drift, P0_UM, DEPTH_UM).steady
    # too short a run (the two blocks reach into the transient) is not steady
    short = x <= DEPTH_UM + 2 * P0_UM - 5.0
    assert not steadiness(x[short], steady[short], P0_UM, DEPTH_UM).steady


def test_rejects_bad_input():
    with pytest.raises(ValueError):
        steady_stats([0.0, 2.0, 1.0], [1.0, 1.0, 1.0], 1.0, 0.0)
    with pytest.raises(ValueError):
        steady_stats([0.0, 1.0], [1.0], 1.0, 0.0)



def test_a_window_that_fits_to_rounding_is_analysed():
    # two blocks short by 5e-10 of a block: steady_window_um counts them (its slack is 1e-9
    # of a block), so block_means must accept the window's start a hair before the first sample
    p = 30.0
    x = np.linspace(0.0, 2 * p * (1 - 2.5e-10), 601)
    start, end, n = steady_window_um(x, p, 0.0)
    assert n == 2 and start < x[0]
    st = steady_stats(x, np.full(x.size, 3.0), p, 0.0)
    assert st.mean == pytest.approx(3.0)
