"""Statistics over microstructures (report/tables.ensemble_table, ensemble.csv): cases that
differ only in the layer offset, against hand-computed means and standard deviations."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from cfrpcut.report import tables
from cfrpcut.report.build import build_report, microstructure_group
from cfrpcut.scene.zones import build_scene
from test_report_build import _case, _history, _write_case


def test_ensemble_of_three_offsets_and_groups_left_out():
    base = {"method": "fem", "dimension": 2, "theta_deg": 90.0, "resolution_um": 1.0,
            "scaled_speed_m_per_s": 25.0}
    rows = [{**base, "alias": f"o{o}", "layer_offset_um": o, "microstructure_group": "a",
             "Fc_mean_N_per_mm": fc, "Fc_sem_N_per_mm": s, "Ft_mean_N_per_mm": 1.0, "Ft_sem_N_per_mm": 0.1}
            for o, fc, s in ((5.0, 2.9, 0.2), (0.0, 3.0, 0.1), (2.5, 2.6, 0.2))]
    rows += [{**base, "alias": "one", "resolution_um": 0.75, "layer_offset_um": 0.0,
              "microstructure_group": "b", "Fc_mean_N_per_mm": 2.5},        # one offset only
             {**base, "alias": "same1", "layer_offset_um": 0.0, "microstructure_group": "c",
              "Fc_mean_N_per_mm": 1.0},
             {**base, "alias": "same2", "layer_offset_um": 0.0, "microstructure_group": "c",
              "Fc_mean_N_per_mm": 2.0}]                                          # one offset twice
    t = tables.ensemble_table(tables.forces_frame(rows))
    assert len(t) == 1
    r = t.iloc[0]
    assert r["n_cases"] == 3 and r["layer_offsets_um"] == "0 2.5 5" and r["aliases"] == "o0.0 o2.5 o5.0"
    # mean 8.5/3; squared deviations 1/36, 49/900, 1/225 sum to 0.26/3; over n − 1 = 2
    assert r["Fc_mean_N_per_mm"] == pytest.approx(8.5 / 3, rel=1e-12)
    sd = math.sqrt(0.26 / 6)
    assert r["Fc_std_between_N_per_mm"] == pytest.approx(sd, rel=1e-12)
    assert r["Fc_sem_N_per_mm"] == pytest.approx(sd / math.sqrt(3), rel=1e-12)
    assert r["Fc_sem_within_rms_N_per_mm"] == pytest.approx(math.sqrt(0.03), rel=1e-12)
    assert r["Ft_std_between_N_per_mm"] == 0.0 and r["Ft_sem_within_rms_N_per_mm"] == pytest.approx(0.1)
    assert len(tables.ensemble_table(tables.forces_frame(rows[3:]))) == 0
    # a case without a steady mean is left out of that force's statistics, and counted
    rows[1]["Ft_mean_N_per_mm"] = math.nan
    r = tables.ensemble_table(tables.forces_frame(rows)).iloc[0]
    assert (r["Fc_n"], r["Ft_n"]) == (3, 2) and r["Ft_mean_N_per_mm"] == 1.0


def test_microstructure_group_ignores_the_name_and_the_offset_only():
    a = _case("sph", 90.0, **{"name": "a", "workpiece.layer_offset_um": 0.0})
    b = _case("sph", 90.0, **{"name": "b", "workpiece.layer_offset_um": 5.0})
    c = _case("sph", 90.0, **{"name": "a", "materials.matrix.density_kg_per_m3": 1140.0})
    assert microstructure_group(a) == microstructure_group(b) != microstructure_group(c)


def test_report_writes_the_ensemble_of_offset_cases(tmp_path):
    """Three layer offsets with known steady means (the synthetic histories have them exactly
    over whole p-blocks, test_report_build) and one case of other physics at offset 0, which
    stays out of the ensemble."""
    root = tmp_path / "camp"
    root.mkdir()
    fc = {0.0: 0.05, 2.5: 0.07, 5.0: 0.06}
    for o, f in fc.items():
        case = _case("sph", 90.0, **{"name": f"o{o:g}", "workpiece.layer_offset_um": o})
        _write_case(root, case, _history(build_scene(case), f, 0.5 * f))
    other = _case("sph", 90.0, **{"name": "light", "materials.matrix.density_kg_per_m3": 1140.0})
    _write_case(root, other, _history(build_scene(other), 0.2, 0.1))
    out = build_report(root, out=root / "rep", plots=False)
    assert set(out.forces["layer_offset_um"]) == {0.0, 2.5, 5.0}
    t = pd.read_csv(out.out_dir / "ensemble.csv")
    assert len(t) == 1 and t.iloc[0]["n_cases"] == 3
    # each case's mean is read back within 0.1 % (test_report_build), 6e-5 N/mm here; that
    # moves their standard deviation of 0.01 by at most ~1 %
    assert t.iloc[0]["Fc_mean_N_per_mm"] == pytest.approx(0.06, rel=1e-3)
    assert t.iloc[0]["Fc_std_between_N_per_mm"] == pytest.approx(0.01, rel=1e-2)
    assert "## Over microstructures" in (out.out_dir / "report.md").read_text()
