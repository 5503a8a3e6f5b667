"""Steady-window statistics of a force history (DESIGN.md "Steady"; docs/analysis.md).

Pure functions of numpy arrays. Tool displacement in µm (the history's
`tool_displacement_m` × 1e6), forces in any unit (the results come back in the same unit,
N/mm for `Fc_N_per_mm`). Averages are taken over *tool travel*, not samples: the signal is
interpolated piecewise-linearly between samples and integrated exactly over each block, so
the result does not depend on where the samples fall nor on a non-uniform sampling (the
speed ramp).

The steady window (the rule):
- the transient ends `transient_um` after the tool's start: the travel to first contact plus
  the depth of cut (`default_transient_um`) — the chip needs about one depth of cut of
  travel to form (the primary shear plane reaches the free surface);
- the window is the largest whole number n ≥ 1 of blocks of length p(θ)
  (`cfrpcut.scene.rules.period_along_cut_um`) that fits between the end of the transient and
  the last sample, counted back from the last sample (so the most developed part of the cut
  is used and the window ends at the end of the run). Whole blocks average out the
  microstructure period and, at 0°, the chip cycle.

Standard error: batch means over the p-blocks, se = sd(block means) / √n. A force history
is strongly autocorrelated (sampled far more densely than its correlation length, and
periodic with the chip cycle at 0°); the naive σ/√N is then wrong by orders of magnitude, and
an effective sample size from the autocorrelation function is ill-defined for a periodic
signal (its autocorrelation does not decay). The means of whole p-blocks remove the
periodic part exactly and are nearly independent once p exceeds the correlation length, so
their scatter is the honest error. With n = 2 blocks the estimate has one degree of freedom:
se is reported with `n_blocks` so a reader can judge it; for n < 2 it is NaN.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

# DESIGN.md "Steady": the means of Fc over the last two p-blocks agree within 10 %.
STEADY_REL_TOL = 0.10


@dataclass(frozen=True)
class SteadyStats:
    """Steady-window statistics of one series (same unit as the series; travel in µm)."""

    mean: float
    std: float
    sem: float  # standard error of the mean, batch means over the p-blocks (NaN if n_blocks < 2)
    n_blocks: int
    block_means: tuple[float, ...]
    window_start_um: float
    window_end_um: float
    period_um: float

    def as_dict(self, prefix: str = "", unit_suffix: str = "") -> dict:
        """Flat dict for /summary or a CSV row: {prefix}mean{unit_suffix}, ..."""
        d = asdict(self)
        return {
            f"{prefix}mean{unit_suffix}": d["mean"],
            f"{prefix}std{unit_suffix}": d["std"],
            f"{prefix}sem{unit_suffix}": d["sem"],
            f"{prefix}n_blocks": d["n_blocks"],
            f"{prefix}block_means{unit_suffix}": list(d["block_means"]),
            f"{prefix}window_start_um": d["window_start_um"],
            f"{prefix}window_end_um": d["window_end_um"],
        }


@dataclass(frozen=True)
class SteadyCheck:
    """DESIGN.md steadiness test on the last two p-blocks."""

    steady: bool
    last_mean: float
    previous_mean: float
    rel_diff: float  # |last − previous| / (½(|last| + |previous|))
    tol: float


def default_transient_um(depth_of_cut_um: float, contact_travel_um: float = 0.0) -> float:
    """Travel from the tool's start after which the window may begin: first contact + depth of cut."""
    return float(contact_travel_um) + float(depth_of_cut_um)


def _check(x_um, f) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x_um, dtype=np.float64)
    y = np.asarray(f, dtype=np.float64)
    if x.ndim != 1 or y.shape != x.shape:
        raise ValueError(f"displacement and series must be 1-D of equal length, got {x.shape} and {y.shape}")
    if x.size < 2:
        raise ValueError("need at least two samples")
    if np.any(np.diff(x) < 0.0):
        raise ValueError("tool displacement must be non-decreasing (the tool travels +x)")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("displacement and series must be finite")
    return x, y


def _cumulative(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """C[i] = ∫_{x0}^{x_i} f dx of the piecewise-linear interpolant (trapezoid rule)."""
    c = np.zeros_like(x)
    c[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))
    return c


def _integrals_to(x: np.ndarray, y: np.ndarray, c: np.ndarray, a, last=None) -> np.ndarray:
    """∫_{x0}^{a_q} of the piecewise-linear interpolant of the samples 0..last_q (default: all),
    exact for x0 ≤ a_q ≤ x[last_q]; vectorised over a. The arithmetic is that of the samples
    truncated after last_q (the segment index is clamped to last_q − 1, and the prefix of the
    cumulative sum is the truncated one), so a test of the history up to a sample gives the
    same bits whether it runs on the whole history or on the history as it was then."""
    a = np.asarray(a, dtype=np.float64)
    last = np.full(a.shape, x.size - 1) if last is None else np.asarray(last)
    k = np.searchsorted(x, a, side="right") - 1
    k = np.minimum(np.maximum(k, 0), last - 1)
    fa = np.interp(a, x, y)
    return c[k] + 0.5 * (y[k] + fa) * (a - x[k])


def block_means(x_um, f, edges_um) -> np.ndarray:
    """Mean of the piecewise-linear interpolant of f over each [edges[i], edges[i+1]] (µm)."""
    x, y = _check(x_um, f)
    e = np.asarray(edges_um, dtype=np.float64)
    # steady_window_um lets a window fit with 1e-9 of a block to spare, which is at most 1e-9
    # of the span: accept its edges here to that slack
    tol = 1e-9 * max(1.0, float(x[-1] - x[0]))
    if e[0] < x[0] - tol or e[-1] > x[-1] + tol:
        raise ValueError(f"block edges [{e[0]:g}, {e[-1]:g}] µm outside the samples [{x[0]:g}, {x[-1]:g}] µm")
    c = _cumulative(x, y)
    integ = _integrals_to(x, y, c, e)
    return np.diff(integ) / np.diff(e)


def steady_window_um(x_um, period_um: float, transient_um: float) -> tuple[float, float, int]:
    """(start, end, n_blocks): whole p-blocks between the transient's end and the last sample.

    n_blocks = 0 (and start = end) when not even one block fits.
    """
    x = np.asarray(x_um, dtype=np.float64)
    if not period_um > 0.0:
        raise ValueError(f"period_um = {period_um}: must be > 0")
    end = float(x[-1])
    begin = max(float(transient_um), float(x[0]))
    # a relative slack so that a window that fits exactly is not lost to rounding
    n = int(math.floor((end - begin) / period_um + 1e-9)) if end > begin else 0
    return end - n * period_um, end, n


def steady_stats(x_um, f, period_um: float, transient_um: float) -> SteadyStats:
    """Mean, std, standard error (batch means over p-blocks) of f in the steady window.

    x_um: tool displacement (µm), non-decreasing; f: the series; period_um: p(θ) in µm;
    transient_um: travel (µm, from the tool's start) after which the window may begin.
    std is the travel-weighted standard deviation of f in the window (the force's spread,
    not the error of its mean). With no whole block after the transient every value is NaN.
    """
    x, y = _check(x_um, f)
    start, end, n = steady_window_um(x, period_um, transient_um)
    if n < 1:
        nan = float("nan")
        return SteadyStats(nan, nan, nan, 0, (), start, end, float(period_um))
    edges = start + period_um * np.arange(n + 1)
    edges[-1] = end
    bm = block_means(x, y, edges)
    mean = float(np.mean(bm))  # equal blocks: the window mean is the mean of the block means
    sq = block_means(x, (y - mean) ** 2, np.array([start, end]))[0]
    std = math.sqrt(max(sq, 0.0))
    sem = float(np.std(bm, ddof=1) / math.sqrt(n)) if n >= 2 else float("nan")
    return SteadyStats(mean, std, sem, n, tuple(float(b) for b in bm), start, end, float(period_um))


def steadiness_at(x_um, fc, period_um: float, transient_um: float = 0.0, indices=None,
                  tol: float = STEADY_REL_TOL) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`steadiness` of the history as it was at each sample of `indices` (default: every
    sample): the test on samples 0..i, vectorised. Returns (steady (m,) bool, last_mean,
    previous_mean, rel_diff), NaN means where the two blocks do not both fit after the
    transient. One pass over the history, so the run's automatic stop can test every new
    sample (cfrpcut.analysis.monitor) at the cost of one test."""
    x, y = _check(x_um, fc)
    idx = np.arange(x.size) if indices is None else np.asarray(indices, dtype=np.int64)
    m = idx.size
    steady = np.zeros(m, bool)
    last_m, prev_m, rel = (np.full(m, np.nan) for _ in range(3))
    if m == 0:
        return steady, last_m, prev_m, rel
    end = x[idx]
    start = end - 2.0 * period_um
    fits = (idx >= 1) & ~(start < np.maximum(float(transient_um), float(x[0]))
                          - 1e-9 * np.maximum(1.0, np.abs(end)))
    q = np.nonzero(fits)[0]
    if q.size == 0:
        return steady, last_m, prev_m, rel
    e0, e2 = start[q], end[q]
    e1 = e2 - period_um
    c = _cumulative(x, y)
    i0, i1, i2 = (_integrals_to(x, y, c, e, idx[q]) for e in (e0, e1, e2))
    prev_m[q] = (i1 - i0) / (e1 - e0)
    last_m[q] = (i2 - i1) / (e2 - e1)
    scale = 0.5 * (np.abs(last_m[q]) + np.abs(prev_m[q]))
    ok = scale != 0.0  # two zero means are not steady (nothing was cut)
    r = np.full(q.size, np.nan)
    r[ok] = np.abs(last_m[q][ok] - prev_m[q][ok]) / scale[ok]
    rel[q] = r
    steady[q] = ok & (r <= tol)
    return steady, last_m, prev_m, rel


def steadiness(x_um, fc, period_um: float, transient_um: float = 0.0, tol: float = STEADY_REL_TOL) -> SteadyCheck:
    """DESIGN.md "Steady": the means of Fc over the last two p-blocks agree within `tol` (10 %).

    The two blocks end at the last sample and must both lie after the transient; otherwise the
    run is not (yet) steady. Agreement is relative to the mean magnitude of the two blocks:
    |m_last − m_prev| ≤ tol · ½(|m_last| + |m_prev|); two zero means are not steady (no cut).
    (`steadiness_at` for the last sample: one implementation.)
    """
    x = np.asarray(x_um, dtype=np.float64)
    s, last_m, prev_m, rel = steadiness_at(x, fc, period_um, transient_um, [x.size - 1], tol)
    return SteadyCheck(bool(s[0]), float(last_m[0]), float(prev_m[0]), float(rel[0]), tol)
