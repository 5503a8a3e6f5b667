"""Quasi-static flags and the energy balance from a run's history (DESIGN.md "Quasi-static").

Pure functions of the `/history` arrays: `{name: 1-D array}` with energies named
`<term>_J` (3D strip, J) or `<term>_J_per_m` (2D, per metre of width); only ratios are
formed, so either unit works as long as one history uses one. Terms follow docs/engine.md
"Energies and the balance": `internal` is the stress power ∫σ:D (elastic + plastic +
damage) and *contains* `plastic` and `damage`; every term is cumulative.

- KE/IE = kinetic / internal, the largest value over the samples considered (the steady
  window when given: at the start of the cut IE → 0 and the ratio means nothing);
  quasi-static needs ≤ 5 % throughout. Reported beside it: the mean, and the share of the
  samples above 5 % (the max alone does not tell one early spike from a run that is
  dynamic throughout).
- viscous ratio = (viscous + bulk_viscous) / (plastic + damage), as increments over the
  samples considered (the dissipation spent while cutting steadily); ≤ 5 %.
- hourglass ratio = Δhourglass / Δinternal over the same samples (FEM; reported only).
- energy balance error = |residual| / |W_ext| at the last sample (and the largest value
  once W_ext has reached 10 % of its final value), W_ext = external_tool + external_bc (or
  `external`); residual = the history's `residual` when present, else
  KE + internal + viscous + bulk_viscous + hourglass + artificial_stress + cohesive + eroded
  + self_contact + penalty + friction + contact_damping − W_ext, minus its value at the first sample.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

KE_IE_MAX = 0.05  # DESIGN.md: KE/IE ≤ 5 %
VISCOUS_MAX = 0.05  # DESIGN.md: viscous dissipation ≤ 5 % of plastic + damage dissipation
# W_ext below this fraction of its final value: the relative residual is not yet meaningful
EXTERNAL_MIN_FRACTION = 0.10

VISCOUS_TERMS = ("viscous", "bulk_viscous")
STORED_AND_DISSIPATED = ("kinetic", "internal", "viscous", "bulk_viscous", "hourglass", "artificial_stress",
                         "cohesive", "eroded", "self_contact", "penalty", "friction", "contact_damping")


def term(history: Mapping, name: str):
    """The energy series `name` (`name_J` or `name_J_per_m`) as float64, or None if absent."""
    for key in (f"{name}_J", f"{name}_J_per_m", name):
        if key in history:
            return np.asarray(history[key], dtype=np.float64)
    return None


def _zero_if_none(x, n):
    return np.zeros(n) if x is None else x


def external_work(history: Mapping) -> np.ndarray:
    """W_ext = external_tool + external_bc, or `external` where the history has only that."""
    tool, bc = term(history, "external_tool"), term(history, "external_bc")
    if tool is None and bc is None:
        ext = term(history, "external")
        if ext is None:
            raise KeyError("history has no external work (external_tool_J / external_bc_J / external_J)")
        return ext
    n = (tool if tool is not None else bc).size
    return _zero_if_none(tool, n) + _zero_if_none(bc, n)


def energy_residual(history: Mapping) -> np.ndarray:
    """Balance residual per sample (the history's own when present), zero at the first sample."""
    own = term(history, "residual")
    if own is not None:
        return own - own[0]
    w = external_work(history)
    total = np.zeros_like(w)
    for name in STORED_AND_DISSIPATED:
        t = term(history, name)
        if t is not None:
            total = total + t
    r = total - w
    return r - r[0]


@dataclass(frozen=True)
class QuasiStatic:
    ke_over_ie: float  # max over the samples considered
    ke_over_ie_mean: float
    ke_over_ie_share_above_limit: float  # fraction of the samples considered with KE/IE > 5 %
    viscous_ratio: float
    energy_balance_error: float  # at the last sample
    energy_balance_error_max: float  # max once W_ext ≥ 10 % of its final value
    hourglass_ratio: float  # Δhourglass / Δinternal over the window (reported, not a flag)
    ke_ok: bool
    viscous_ok: bool
    quasi_static: bool

    def as_dict(self) -> dict:
        return asdict(self)


def _ke_ie_samples(kinetic, internal, select):
    """KE/IE of the selected samples with IE > 0 (maybe empty); a selected sample with a NaN
    KE or IE gives NaN (so the max and the flag cannot pass on a broken history)."""
    ke = np.asarray(kinetic, dtype=np.float64)
    ie = np.asarray(internal, dtype=np.float64)
    sel = np.ones(ke.size, bool) if select is None else np.asarray(select, bool)
    sel = sel & ((ie > 0.0) | np.isnan(ie) | np.isnan(ke))
    return ke[sel] / ie[sel]


def ke_over_ie(kinetic, internal, select=None) -> tuple[float, float]:
    """(max, mean) of KE/IE over the selected samples with IE > 0 (NaN if one of them is
    NaN); (inf, inf) if none."""
    r = _ke_ie_samples(kinetic, internal, select)
    if r.size == 0:
        return float("inf"), float("inf")
    return float(r.max()), float(r.mean())


def ke_over_ie_share_above(kinetic, internal, select=None, limit: float = KE_IE_MAX) -> float:
    """Fraction of the selected samples with IE > 0 whose KE/IE exceeds `limit`; NaN if none
    or if one of them is NaN."""
    r = _ke_ie_samples(kinetic, internal, select)
    return float(np.mean(r > limit)) if r.size and not np.isnan(r).any() else float("nan")


def viscous_ratio(viscous, plastic, damage=None, bulk_viscous=None, start: int = 0) -> float:
    """(Δviscous + Δbulk_viscous) / (Δplastic + Δdamage) from sample `start` to the last."""
    def inc(x):
        if x is None:
            return 0.0
        x = np.asarray(x, dtype=np.float64)
        return float(x[-1] - x[start])

    den = inc(plastic) + inc(damage)
    num = inc(viscous) + inc(bulk_viscous)
    if den <= 0.0:
        return float("inf") if num > 0.0 else float("nan")
    return num / den


def energy_balance_error(history: Mapping) -> tuple[float, float]:
    """(|residual| / |W_ext| at the end, the max once W_ext ≥ 10 % of its final value)."""
    w = external_work(history)
    w = w - w[0]
    r = energy_residual(history)
    wf = abs(float(w[-1]))
    if wf == 0.0:
        return float("nan"), float("nan")
    sel = np.abs(w) >= EXTERNAL_MIN_FRACTION * wf
    return abs(float(r[-1])) / wf, float(np.max(np.abs(r[sel]) / np.abs(w[sel])))


def quasi_static(history: Mapping, window_start_index: int = 0) -> QuasiStatic:
    """All flags from a history; samples from `window_start_index` on (the steady window:
    `np.searchsorted(travel_um, stats.window_start_um)`). A history without external work
    gets NaN energy-balance errors; the flags need only KE/IE and the viscous ratio."""
    ke, ie = term(history, "kinetic"), term(history, "internal")
    if ke is None or ie is None:
        raise KeyError("history needs kinetic and internal energies")
    sel = np.arange(ke.size) >= window_start_index
    kmax, kmean = ke_over_ie(ke, ie, sel)
    k_share = ke_over_ie_share_above(ke, ie, sel)
    vr = viscous_ratio(term(history, "viscous"), term(history, "plastic"), term(history, "damage"),
                       term(history, "bulk_viscous"), start=window_start_index)
    try:
        e_end, e_max = energy_balance_error(history)
    except KeyError:  # no external work in the history: the balance cannot be formed
        e_end, e_max = float("nan"), float("nan")
    hg = term(history, "hourglass")
    d_ie = float(ie[-1] - ie[window_start_index])
    hg_ratio = float(hg[-1] - hg[window_start_index]) / d_ie if hg is not None and d_ie > 0.0 else float("nan")
    ke_ok = bool(kmax <= KE_IE_MAX)
    v_ok = bool(vr <= VISCOUS_MAX)  # NaN (no dissipation of either kind) is not ok
    return QuasiStatic(kmax, kmean, k_share, vr, e_end, e_max, hg_ratio, ke_ok, v_ok, ke_ok and v_ok)
