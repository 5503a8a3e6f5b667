"""Observed order of convergence from three resolutions (analysis/convergence.py) and the
report's resolution_order.csv, against results of the form f(h) = f0 + C h^p whose order and
limit are known exactly."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from cfrpcut.analysis.convergence import observed_order
from cfrpcut.report import tables
from cfrpcut.report.build import build_report
from cfrpcut.scene.zones import build_scene
from test_report_build import _case, _history, _write_case


@pytest.mark.parametrize("h", [(0.5, 1.0, 2.0), (0.5, 0.75, 1.0), (0.75, 1.0, 1.5)])
@pytest.mark.parametrize("p", [0.8, 1.0, 2.3])
def test_order_and_limit_of_a_power_law(h, p):
    f = [2.0 + 0.7 * x ** p for x in h]
    o = observed_order(h[::-1], f[::-1])  # any order of the inputs
    assert o["kind"] == "monotone"
    # exact data: the root is bisected to 1e-13, so p and f0 come back to round-off
    assert o["p"] == pytest.approx(p, rel=1e-9)
    assert o["f_ext"] == pytest.approx(2.0, rel=1e-9)
    # GCI = 1.25 |f1 - f2| / f1 / (r21^p - 1), and f1 - f_ext = (f2 - f1) / (r21^p - 1)
    assert o["gci_fine"] == pytest.approx(1.25 * abs(f[0] - 2.0) / f[0], rel=1e-9)


def test_oscillating_diverging_noisy_and_flat_results_get_no_order():
    assert observed_order([1, 1.5, 2], [1.0, 1.2, 1.1])["kind"] == "oscillatory"
    d = observed_order([1, 1.5, 2], [1.0, 1.2, 1.3])  # the fine difference is the larger
    assert d["kind"] == "divergent" and math.isnan(d["p"]) and math.isnan(d["f_ext"])
    # a monotone set whose last difference (0.1) is under 2 standard errors (2 × 0.071)
    n = observed_order([1, 1.5, 2], [1.0, 1.1, 1.5], sem=[0.05, 0.05, 0.05])
    assert n["kind"] == "within noise" and math.isnan(n["p"])
    assert observed_order([1, 1.5, 2], [1.0, 1.1, 1.5], sem=[0.01, 0.01, 0.01])["kind"] == "monotone"
    assert observed_order([1, 2, 3], [4.0, 4.0, 4.0])["kind"] == "no change"
    # a standard error missing (a window of one block): the differences cannot be judged
    assert observed_order([1, 1.5, 2], [1.0, 1.1, 1.5], sem=[0.01, math.nan, 0.01])["kind"] == "noise unknown"
    # shrinking ten-million-fold over a doubling: faster than any order up to 20, not divergent
    assert observed_order([1, 2, 4], [1.0, 1.0 + 1e-7, 2.0])["kind"] == "order above 20"
    # an order just inside the bracket is found (p = 19 from exact power-law data)
    o = observed_order([1, 1.1, 1.2], [1.0 + x ** 19 for x in (1, 1.1, 1.2)])
    assert o["kind"] == "monotone" and o["p"] == pytest.approx(19.0, rel=1e-6)
    assert observed_order([1, 2, 3], [4.0, math.nan, 4.5])["kind"] == "missing"  # an unsteady case
    with pytest.raises(ValueError):
        observed_order([1, 1, 2], [1.0, 1.1, 1.2])
    with pytest.raises(ValueError):
        observed_order([1, math.nan, 2], [1.0, 1.1, 1.2])


def _frame(rows):
    base = {"method": "fem", "dimension": 2, "theta_deg": 90.0, "scaled_speed_m_per_s": 25.0,
            "Fc_sem_N_per_mm": 0.0, "Ft_sem_N_per_mm": 0.0}  # exact values
    return tables.forces_frame([{**base, **r} for r in rows])


def test_table_takes_the_three_finest_of_each_sweep_and_skips_ties():
    h = [0.5, 0.75, 1.0, 2.0]
    f = _frame([{"alias": f"s{x}", "resolution_um": x, "Fc_mean_N_per_mm": 2.0 + 0.7 * x ** 2,
                 "Ft_mean_N_per_mm": 1.0 + (-0.1) ** int(4 * x)} for x in h]
               + [{"alias": f"t{k}", "theta_deg": 0.0, "resolution_um": x, "Fc_mean_N_per_mm": 1.0 + k}
                  for k, x in enumerate((1.0, 1.0, 1.5, 2.0))]
               + [{"alias": f"u{x}", "theta_deg": 45.0, "resolution_um": x, "scaled_speed_m_per_s": math.nan,
                   "Fc_mean_N_per_mm": 1.0 + x ** 2, "Ft_mean_N_per_mm": 1.0} for x in (1.0, 1.5, 2.0)])
    t = tables.resolution_order_table(f)
    # θ = 90°, and 45° whose speed is missing (a group of its own); not 0°: two cases at 1 µm
    assert sorted(set(t["theta_deg"])) == [45.0, 90.0] and len(t) == 4
    t = t[t["theta_deg"] == 90.0]
    fc = t[t["component"] == "Fc"].iloc[0]
    assert (fc["h1_um"], fc["h2_um"], fc["h3_um"]) == (0.5, 0.75, 1.0)
    assert fc["aliases"] == "s0.5 s0.75 s1.0"
    assert fc["kind"] == "monotone" and fc["order"] == pytest.approx(2.0, rel=1e-9)
    assert fc["extrapolated_N_per_mm"] == pytest.approx(2.0, rel=1e-9)
    assert t[t["component"] == "Ft"].iloc[0]["kind"] == "oscillatory"
    assert len(tables.resolution_order_table(f.iloc[:2])) == 0  # two resolutions: no order


def test_report_writes_the_order_of_a_resolution_sweep(tmp_path):
    """Three SPH spacings with steady means 0.05 + 0.02 h² (Fc) and an oscillating Ft: the
    report finds p = 2 and the limit 0.05 N/mm from the HDF5 files (the synthetic histories
    have these means exactly over whole p-blocks, test_report_build)."""
    root = tmp_path / "camp"
    root.mkdir()
    ft = {1.0: 0.05, 1.5: 0.06, 2.0: 0.055}
    for s in (1.0, 1.5, 2.0):
        case = _case("sph", 0.0, **{"name": f"theta-0_s{s:g}", "method.spacing_um": s})
        _write_case(root, case, _history(build_scene(case), 0.05 + 0.02 * s ** 2, ft[s]))
    out = build_report(root, out=root / "rep", plots=False)
    t = pd.read_csv(out.out_dir / "resolution_order.csv")
    fc = t[t["component"] == "Fc"].iloc[0]
    assert fc["kind"] == "monotone"
    assert fc["order"] == pytest.approx(2.0, rel=1e-3)  # means read back from the steady window
    assert fc["extrapolated_N_per_mm"] == pytest.approx(0.05, rel=1e-3)
    assert t[t["component"] == "Ft"].iloc[0]["kind"] == "oscillatory"
    assert "### Resolution order" in (out.out_dir / "report.md").read_text()
