"""`cfrpcut report` on a fake campaign directory of synthetic results (issue 7 "Reports", issue 8).

The results are written by `write_result` with real scenes (build_scene) and synthetic
histories whose steady means are known exactly: a constant plus a sawtooth of the
microstructure period p(θ), whose mean over whole periods is the constant (the window of
analysis/steady.py is whole p-blocks). SPH frames are a 1 µm lattice with a flat machined
surface at a known height behind the tool, damage down to a known depth and the removed
material put into detached chip blocks (three → segmented, one → continuous).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from cfrpcut.config import apply_overrides, case_to_yaml, parse_yaml_text, validate_case
from cfrpcut.config.template import template_yaml
from cfrpcut.report import claims as rc
from cfrpcut.report import tables
from cfrpcut.report.build import build_report
from cfrpcut.report.cli import report
from cfrpcut.results.hdf5 import write_result
from cfrpcut.scene.zones import build_scene

MEASURED = Path(__file__).parent / "data" / "measured-example.csv"

# known steady means (N/mm): FEM Ft above SPH at 45° (claim fails there); FEM Fc at 45° under
# 5 % of SPH's (no ratio)
SPH = {0.0: (0.08, 0.05), 45.0: (0.10, 0.06), 90.0: (0.12, 0.07)}
FEM = {0.0: (0.06, 0.04), 45.0: (0.004, 0.07), 90.0: (0.10, 0.05)}
BB_TRUE_UM = 4.0  # bouncing back put into the SPH frames
DAMAGE_TRUE_UM = 12.0  # SPH damage depth below the cutting plane in the frames
FEM_DAMAGE_UM = 5.0  # FEM failed-element depth, given in its /summary


def _case(method, theta, **over):
    raw = parse_yaml_text(template_yaml(method=method, orientation_deg=theta, dimension=2))
    raw = apply_overrides(raw, over) if over else raw
    return validate_case(raw)


def _history(scene, fc_mean, ft_mean, n=1500):
    a = scene.summary()
    x_um = np.linspace(0.0, a["tool_travel_um"], n)
    p = a["period_along_cut_um"]
    saw = ((x_um / p) % 1.0) - 0.5  # zero mean over each whole period
    return {"time_s": x_um * 1e-6 / 0.4, "tool_displacement_m": x_um * 1e-6,
            "Fc_N_per_mm": fc_mean * (1 + 0.4 * saw), "Ft_N_per_mm": ft_mean * (1 - 0.3 * saw),
            "kinetic_J_per_m": 0.001 * np.ones(n), "internal_J_per_m": np.linspace(0.01, 1.0, n),
            "plastic_J_per_m": np.linspace(0.0, 0.8, n), "viscous_J_per_m": np.linspace(0.0, 0.01, n)}


def _sph_frames(scene, n_chip_blocks):
    """frame 0: intact lattice; last frame: machined surface at y_tool + BB behind the tool,
    damage to DAMAGE_TRUE below the cutting plane, chip in `n_chip_blocks` detached blocks."""
    a = scene.summary()
    s = a["resolution_um"]
    tool_x, tool_y = scene.tool_end_um
    xs = np.arange(tool_x - 70.0, tool_x + 40.0, s) + 0.5 * s
    ys = -np.arange(0.0, 45.0, s) - 0.5 * s  # centres half a spacing inside the top y = 0
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    p0 = np.column_stack([X.ravel(), Y.ravel()])
    p1 = p0.copy()
    alive = np.ones(len(p0), bool)
    y_s = tool_y + BB_TRUE_UM
    removed = (p0[:, 0] < tool_x + 20.0) & (p0[:, 1] > y_s - 0.5 * s + 1e-9)
    # the tool's own region: no particles there (kept out of the chip's rake-face layer)
    alive[(p0[:, 0] > tool_x - 2.0) & (p0[:, 0] < tool_x + 20.0) & (p0[:, 1] > tool_y - 3.0)] = False
    idx = np.flatnonzero(removed & alive)
    for k, part in enumerate(np.array_split(idx, n_chip_blocks)):
        m = len(part)
        w = int(math.ceil(math.sqrt(m)))
        gx, gy = np.divmod(np.arange(m), w)
        p1[part, 0] = tool_x - 60.0 + 40.0 * k + gx * s
        p1[part, 1] = 20.0 + gy * s
    damage = np.zeros(len(p0))
    damage[(p0[:, 1] >= tool_y - DAMAGE_TRUE_UM + 0.5 * s - 1e-9) & (p0[:, 0] < tool_x)] = 1.0
    phase = (np.floor(p0[:, 1] / 6.0) % 2).astype(np.int8)
    f0 = {"time_s": 0.0, "step": 0, "tool_x_m": scene.tool_start_um[0] * 1e-6, "position_m": p0 * 1e-6,
          "phase": phase, "damage": np.zeros(len(p0)), "alive": np.ones(len(p0), bool)}
    f1 = {"time_s": 1e-6, "step": 100, "tool_x_m": tool_x * 1e-6, "position_m": p1 * 1e-6,
          "phase": phase, "damage": damage, "alive": alive}
    return [f0, f1]


def _write_case(root, case, hist, frames=(), summary=None, status="done"):
    d = root / f"{case.name}-0123456789ab"
    d.mkdir()
    (d / "config.yaml").write_text(case_to_yaml(case))
    scene = build_scene(case)
    path = write_result(d / f"{case.name}.h5", config_yaml=case_to_yaml(case), provenance={"host": "test"},
                        scene=scene, history=hist, frames=list(frames), summary=summary or {})
    (d / "status.json").write_text(json.dumps({"state": status, "alias": case.name, "result": path.name,
                                               "run_time_s": 1.0}))
    return path


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    root = tmp_path_factory.mktemp("campaign")
    for th, (fc, ft) in SPH.items():
        case = _case("sph", th, name=f"theta-{th:g}_sph")
        scene = build_scene(case)
        summary = {"method": "sph", "n_nodes": 5000, "n_steps": 1000, "run_time_s": 100.0}
        if th == 0.0:  # a solver that wrote its steady statistics: read, not recomputed
            summary.update(Fc_mean_N_per_mm=fc, Fc_std_N_per_mm=0.1 * fc, Fc_sem_N_per_mm=0.001,
                           Ft_mean_N_per_mm=ft, Ft_std_N_per_mm=0.1 * ft, Ft_sem_N_per_mm=0.001)
        _write_case(root, case, _history(scene, fc, ft), _sph_frames(scene, 3 if th == 0.0 else 1), summary)
    for th, (fc, ft) in FEM.items():
        case = _case("fem", th, name=f"theta-{th:g}_fem")
        _write_case(root, case, _history(build_scene(case), fc, ft),
                    summary={"method": "fem", "damage_depth_um": 3 * FEM_DAMAGE_UM,  # > SPH's 12: C3 must
                             # compare the failed-element depth, not this
                             "failed_element_depth_um": FEM_DAMAGE_UM, "chip_morphology": "segmented",
                             "n_nodes": 3000, "run_time_s": 50.0})
    # resolution sweep: a coarser SPH case at 0°, 10 % above the finest
    case = _case("sph", 0.0, **{"name": "theta-0_sph_s2", "method.spacing_um": 2.0})
    _write_case(root, case, _history(build_scene(case), 1.1 * SPH[0.0][0], 1.1 * SPH[0.0][1]),
                summary={"run_time_s": 10.0, "n_nodes": 1250})
    # a truncated result and a failed case
    case = _case("sph", 135.0, name="theta-135_sph")
    p = _write_case(root, case, _history(build_scene(case), 0.2, 0.1))
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    d = root / "theta-135_fem-ba9876543210"
    d.mkdir()
    (d / "config.yaml").write_text("name: x\n")
    (d / "status.json").write_text(json.dumps({"state": "failed", "alias": "theta-135_fem",
                                               "error": "FloatingPointError: boom"}))
    out = build_report(root, measured=MEASURED, out=root / "rep")
    return root, out


def _row(df, alias):
    r = df[df["alias"] == alias]
    assert len(r) == 1, alias
    return r.iloc[0]


def test_every_file_written(campaign):
    root, out = campaign
    rep = root / "rep"
    for name in ("forces.csv", "forces.h5", "comparison.csv", "paper_claims.csv", "speed_vs_error.csv",
                 "measured_error.csv", "cases_not_analysed.csv", "report.md", "plots/forces_vs_theta.png",
                 "plots/speed_vs_error.png", "plots/history_theta-0_sph.png", "plots/snapshot_theta-0_sph.png"):
        assert (rep / name).is_file() and (rep / name).stat().st_size > 0, name
    md = (rep / "report.md").read_text()
    assert "![Fc and Ft against θ](plots/forces_vs_theta.png)" in md
    assert "| claim |" in md
    # the missing ParaView index was written beside each analysed result with frames
    sph0 = next(root.glob("theta-0_sph-*"))
    assert (sph0 / "theta-0_sph.xdmf").is_file() and (sph0 / "theta-0_sph.xdmf.h5").is_file()


def test_force_table_equals_known_means(campaign):
    _, out = campaign
    f = out.forces
    assert len(f) == 7  # 3 SPH + 3 FEM + the coarse SPH; the truncated and the failed case skipped
    for method, means in (("sph", SPH), ("fem", FEM)):
        for th, (fc, ft) in means.items():
            r = _row(f, f"theta-{th:g}_{method}")
            # a sawtooth over whole p-blocks: the mean is exact up to the sampling of its jump
            # (1500 samples over ~90 µm: < 0.1 %); docs/analysis.md asks 1 %
            assert r["Fc_mean_N_per_mm"] == pytest.approx(fc, rel=0.01)
            assert r["Ft_mean_N_per_mm"] == pytest.approx(ft, rel=0.01)
            assert r["method"] == method and r["dimension"] == 2 and r["theta_deg"] == th
    # quasi-statics from the energies (no external work: KE/IE and viscous ratio only):
    # KE/IE = 0.001 / IE(window start), IE linear in travel from 0.01 to 1; Δvisc/Δplastic = 0.01/0.8
    r = _row(f, "theta-0_sph")
    a = build_scene(_case("sph", 0.0)).summary()
    start = a["tool_travel_um"] - r["steady_n_blocks"] * a["period_along_cut_um"]
    s0 = start / a["tool_travel_um"]
    assert r["ke_over_ie"] == pytest.approx(0.001 / (0.01 + 0.99 * s0), rel=0.01)
    # the mean of 0.001 / IE over the window (samples even in travel): the integral's mean
    assert r["ke_over_ie_mean"] == pytest.approx(
        0.001 / 0.99 * math.log(1.0 / (0.01 + 0.99 * s0)) / (1.0 - s0), rel=0.01)
    assert r["ke_over_ie_share_above_limit"] == 0.0   # KE/IE > 0.05 only where IE < 0.02
    assert r["viscous_ratio"] == pytest.approx(0.01 / 0.8, rel=0.01)
    assert r["quasi_static"] in (True,) and math.isnan(r["energy_balance_error"])
    assert _row(f, "theta-0_sph")["force_source"] == "summary"
    assert _row(f, "theta-45_sph")["force_source"] == "history"
    assert math.isfinite(_row(f, "theta-45_sph")["Fc_sem_N_per_mm"])
    # forces.csv and forces.h5 hold the same numbers
    csv = pd.read_csv(out.out_dir / "forces.csv")
    import h5py
    with h5py.File(out.out_dir / "forces.h5") as h:
        fc_h5 = h["forces/Fc_mean_N_per_mm"][()]
        aliases = [a.decode() for a in h["forces/alias"][()]]
        assert h["forces/Fc_mean_N_per_mm"].attrs["unit"] == "N/mm"
    assert aliases == list(csv["alias"])
    np.testing.assert_allclose(fc_h5, csv["Fc_mean_N_per_mm"], rtol=1e-9)


def test_a_cut_ending_in_the_transient_has_no_quasi_static_verdict(tmp_path):
    """/summary says the flags' window held one sample (quasi_static_samples = 1): the report
    gives no verdict (None, not False) and says why; with two samples the flags stand."""
    from cfrpcut.report.build import analyse_result
    from cfrpcut.results.hdf5 import read_result
    case = _case("fem", 0.0, name="short")
    hist = _history(build_scene(case), 0.05, 0.03)
    flags = {"ke_over_ie": 0.4, "viscous_ratio": 1.0, "ke_ok": False, "viscous_ok": False,
             "quasi_static": False}
    for n, verdict in ((1, None), (2, False)):
        d = tmp_path / f"n{n}"
        d.mkdir()
        row, _ = analyse_result(read_result(_write_case(d, case, hist, summary={
            **flags, "quasi_static_samples": n})))
        assert row["quasi_static"] is verdict and row["ke_ok"] is verdict
        assert ("cut ended within the transient" in (row["notes"] or "")) == (n == 1)


def test_surface_damage_chip_from_frames(campaign):
    _, out = campaign
    r = _row(out.forces, "theta-0_sph")
    # flat lattice surface: exact up to the half-spacing offset rule (tests of surface.py)
    assert r["bouncing_back_um"] == pytest.approx(BB_TRUE_UM, abs=0.05)
    assert r["actual_depth_of_cut_um"] == pytest.approx(15.0 - BB_TRUE_UM, abs=0.05)
    # the surface particles never moved, so their cells' tops started where they are, BB above
    # the plane the tool's lowest point travels on (one frame measured: the mean is the last)
    assert r["surface_origin_mean_um"] == r["surface_origin_um"] == pytest.approx(BB_TRUE_UM, abs=1e-4)
    assert r["damage_depth_um"] == pytest.approx(DAMAGE_TRUE_UM, abs=1e-6)
    assert math.isnan(r["recovery_drift_um"])  # one frame measured: no change fitted, not 0
    assert r["chip_morphology"] == "segmented"  # three equal blocks: largest 1/3 of the chip
    assert _row(out.forces, "theta-45_sph")["chip_morphology"] == "continuous"
    fem = _row(out.forces, "theta-0_fem")
    assert fem["failed_element_depth_um"] == FEM_DAMAGE_UM and fem["chip_morphology"] == "segmented"
    assert math.isnan(fem["bouncing_back_um"])  # not in its summary, no frames: missing, not invented
    assert "no frames" in fem["notes"]


def test_fibre_layers_of_an_sph_case(tmp_path):
    """The report reads the SPH 90° fibre layers off the particle frames (analysis/fibre_failure.py):
    vertical fibres 7.5 µm wide every 12.5 µm on a 1 µm lattice, the layer crossing the plane
    at x = 16 µm damaged on its front face 11 µm above the plane (at the tool), the one at 28.5 µm
    13 µm below it (bent): two layers failed, half of them below the plane (exact by construction)."""
    from cfrpcut.report.build import analyse_result
    from cfrpcut.results.hdf5 import read_result
    from fibre_layers_support import fibre_lattice, sph_frames
    case = _case("sph", 90.0, name="sph90")
    scene = build_scene(case)
    _, _, c, fibre = fibre_lattice()
    x, y = c[:, 0], c[:, 1]
    hit = {2: fibre & (x > 12.5) & (x < 14.0) & (y > -5.0) & (y < -3.0),
           3: fibre & (x > 25.0) & (x < 32.5) & (y > -29.0) & (y < -27.0)}
    frames = sph_frames(c, fibre, hit, [0.0, 10.0, 20.0, 30.0])
    row, _ = analyse_result(read_result(_write_case(tmp_path, case, _history(scene, 0.1, 0.05), frames)))
    assert row["fibre_layers_failed"] == 2.0 and row["fibre_bending_share"] == 0.5


def test_comparison_ratio_rule(campaign):
    _, out = campaign
    c = pd.read_csv(out.out_dir / "comparison.csv")
    r0 = c[c["theta_deg"] == 0].iloc[0]
    assert r0["Fc_diff_N_per_mm"] == pytest.approx(SPH[0][0] - FEM[0][0], rel=0.02)
    assert r0["Fc_ratio_sph_over_fem"] == pytest.approx(SPH[0][0] / FEM[0][0], rel=0.02)
    r45 = c[c["theta_deg"] == 45].iloc[0]
    assert math.isnan(r45["Fc_ratio_sph_over_fem"])  # FEM 0.004 < 5 % of SPH 0.10
    assert r45["Fc_diff_N_per_mm"] == pytest.approx(0.096, rel=0.02)  # the difference is still given
    assert r45["Ft_ratio_sph_over_fem"] == pytest.approx(0.06 / 0.07, rel=0.02)
    # the rule itself, at its edge
    assert math.isnan(tables.ratio_if_meaningful(1.0, 0.05))
    assert tables.ratio_if_meaningful(1.0, 0.0501) == pytest.approx(1 / 0.0501)
    assert math.isnan(tables.ratio_if_meaningful(1.0, float("nan")))


def _status(claims, claim, theta=None):
    c = claims[claims["claim"] == claim]
    c = c[c["theta_deg"].isna()] if theta is None else c[np.isclose(c["theta_deg"], theta)]
    assert len(c) == 1, (claim, theta)
    return c.iloc[0]["status"]


def test_claims_on_the_campaign(campaign):
    _, out = campaign
    c = pd.read_csv(out.out_dir / "paper_claims.csv")
    assert _status(c, "sph_thrust_above_fem", 0) == rc.HOLDS
    assert _status(c, "sph_thrust_above_fem", 45) == rc.FAILS
    assert _status(c, "sph_thrust_above_fem", 135) == rc.NOT_EVALUATED  # both 135° cases unusable
    assert _status(c, "sph_thrust_above_fem") == rc.FAILS
    assert _status(c, "sph_bouncing_back_0deg", 0) == rc.HOLDS  # 4 µm against r = 5 µm
    assert _status(c, "sph_damage_deeper_than_fem", 0) == rc.HOLDS
    assert _status(c, "sph_damage_depth_paper", 0) == rc.HOLDS  # 12 against ~12
    assert _status(c, "sph_damage_depth_paper", 45) == rc.FAILS  # 12 against ~24
    assert _status(c, "chip_morphology_fig29_sph", 0) == rc.HOLDS
    assert _status(c, "chip_morphology_fig29_sph", 45) == rc.HOLDS
    assert _status(c, "chip_morphology_fig29_fem", 90) == rc.HOLDS
    assert _status(c, "chip_morphology_fig29_fem") == rc.NOT_EVALUATED  # 135° missing
    # measured: SPH Fc 0.08 vs 0.06 measured, FEM 0.06: FEM closer at 0°
    assert _status(c, "sph_fc_closer_to_measured", 0) == rc.FAILS


def _rows(**per_theta):
    rows = []
    for method, vals in per_theta.items():
        for th, d in vals.items():
            rows.append({"alias": f"{method}{th}", "method": method, "dimension": 2, "theta_deg": th,
                         "resolution_um": 1.0, "scaled_speed_m_per_s": 25.0, "edge_radius_um": 5.0, **d})
    return tables.forces_frame(rows)


def test_claims_constructed():
    th4 = (0.0, 45.0, 90.0, 135.0)
    f = _rows(sph={t: {"Ft_mean_N_per_mm": 0.1, "bouncing_back_um": 7.5, "chip_morphology": "continuous"}
                   for t in th4},
              fem={t: {"Ft_mean_N_per_mm": 0.05, "chip_morphology": "powder-like"} for t in th4})
    c = rc.evaluate_claims(f)
    assert _status(c, "sph_thrust_above_fem") == rc.HOLDS  # all four θ, all hold
    assert _status(c, "sph_bouncing_back_0deg", 0) == rc.FAILS  # 2.5 µm off > 2 µm
    assert _status(c, "chip_morphology_fig29_sph", 0) == rc.FAILS  # continuous, paper: segmented
    assert _status(c, "chip_morphology_fig29_fem") == rc.HOLDS
    # no damage depths anywhere: not evaluated, never holds
    assert _status(c, "sph_damage_deeper_than_fem") == rc.NOT_EVALUATED
    assert _status(c, "sph_damage_depth_paper", 90) == rc.NOT_EVALUATED
    assert _status(c, "fem_debond_length_135deg", 135) == rc.NOT_EVALUATED
    for longest, want in ((20.0, rc.HOLDS), (12.0, rc.FAILS), (100.0, rc.FAILS)):  # ~17 µm ± 25 %
        fd = _rows(fem={135.0: {"debond_longest_um": longest, "debond_depth_um": 40.0}})
        assert _status(rc.evaluate_claims(fd), "fem_debond_length_135deg", 135) == want, longest
    for m in ("fem", "sph"):
        assert _status(c, f"{m}_fibre_cut_at_contact_90deg", 90) == rc.NOT_EVALUATED  # no frames measured
        for share, want in ((0.0, rc.HOLDS), (0.2, rc.FAILS)):  # the paper: no layer bent to failure
            fd = _rows(**{m: {90.0: {"fibre_bending_share": share, "fibre_layers_failed": 5.0}}})
            assert _status(rc.evaluate_claims(fd), f"{m}_fibre_cut_at_contact_90deg", 90) == want, (m, share)
    assert _status(c, "sph_fc_closer_to_measured", 0) == rc.NOT_EVALUATED  # no --measured
    # a missing FEM value at one θ: that θ and the whole claim are not evaluated
    f2 = _rows(sph={t: {"Ft_mean_N_per_mm": 0.1} for t in th4},
               fem={t: {"Ft_mean_N_per_mm": 0.05} for t in th4[:3]})
    c2 = rc.evaluate_claims(f2)
    assert _status(c2, "sph_thrust_above_fem", 135) == rc.NOT_EVALUATED
    assert _status(c2, "sph_thrust_above_fem") == rc.NOT_EVALUATED
    f3 = _rows(sph={0.0: {"bouncing_back_um": 3.1}})
    assert _status(rc.evaluate_claims(f3), "sph_bouncing_back_0deg", 0) == rc.HOLDS  # 1.9 µm off


def test_measured_error_and_speed_vs_error(campaign):
    _, out = campaign
    m = pd.read_csv(out.out_dir / "measured_error.csv")
    r = m[(m["method"] == "sph") & (m["theta_deg"] == 0)].iloc[0]
    assert r["Fc_measured_N_per_mm"] == pytest.approx(0.060)
    assert r["Fc_error_rel"] == pytest.approx((0.08 - 0.06) / 0.06, rel=0.02)
    r135 = m[(m["method"] == "sph") & (m["theta_deg"] == 135)].iloc[0]
    assert r135["Fc_measured_N_per_mm"] == pytest.approx(0.30 / 2.0)  # unit N over 2 mm of width
    assert math.isnan(r135["Fc_error_rel"])  # our 135° case is broken: missing, not invented
    s = pd.read_csv(out.out_dir / "speed_vs_error.csv")
    coarse = s[s["alias"] == "theta-0_sph_s2"].iloc[0]
    assert coarse["reference"] == "theta-0_sph"
    assert coarse["Fc_error_ref_rel"] == pytest.approx(0.10, rel=0.02)
    assert coarse["run_time_s"] == 10.0 and coarse["n_nodes"] == 1250
    assert math.isnan(s[s["alias"] == "theta-0_sph"].iloc[0]["Fc_error_ref_rel"])  # the reference itself


def test_a_rerun_replaces_the_report_whole(campaign, tmp_path, monkeypatch):
    """Written into a temporary folder and moved in, report.md last: a rerun without
    --measured leaves no measured_error.csv of the earlier run; a report that fails half-way
    leaves the previous one as it was and no temporary folder; an --out that is a file is
    refused before anything is written."""
    from cfrpcut.report import build

    root, _ = campaign
    out = tmp_path / "rep"
    build_report(root, measured=MEASURED, out=out, plots=False)
    assert (out / "measured_error.csv").is_file()
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def boom(*a, **k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(build, "render_markdown", boom)
    with pytest.raises(OSError):
        build_report(root, out=out, plots=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]    # no temporary folder left
    monkeypatch.undo()
    build_report(root, out=out, plots=False)
    assert not (out / "measured_error.csv").exists() and (out / "report.md").is_file()
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(NotADirectoryError, match="exists and is not a directory"):
        build_report(root, out=f, plots=False)
    assert f.read_text() == "x"


def test_read_measured_errors(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("theta_deg,Fc,Ft,unit\n0,1,2,N\n")
    with pytest.raises(tables.MeasuredError, match="width_mm"):
        tables.read_measured(p)
    p.write_text("theta_deg,Fc,Ft,unit\n0,1,2,kN\n")
    with pytest.raises(tables.MeasuredError, match="unit"):
        tables.read_measured(p)
    # a row with more fields than the header: an error, not its values shifted by one column
    for extra in ("0,1,2,N/mm,extra\n45,1,2,N/mm\n", "0,1,2,N/mm\n45,1,2,N/mm,x,y\n"):
        p.write_text("theta_deg,Fc,Ft,unit\n" + extra)
        with pytest.raises(tables.MeasuredError, match="more fields than the header|Expected 4 fields"):
            tables.read_measured(p)
    # a column given twice (pandas renames the second "Fc.1"), or θ as theta and theta_deg
    for header, twice in (("theta_deg,Fc,Ft,unit,Fc", "Fc"), ("theta_deg,Fc,Ft,unit,theta", "theta_deg")):
        p.write_text(header + "\n0,1,2,N/mm,3\n")
        with pytest.raises(tables.MeasuredError, match=f"column\\(s\\) {twice} given twice"):
            tables.read_measured(p)
    p.write_text("theta,Fc,Ft,unit\n0,100,50,N/m\n0,300,150,N/m\n")
    m = tables.read_measured(p)
    assert m.iloc[0]["Fc_N_per_mm"] == pytest.approx(0.2) and m.iloc[0]["n_measurements"] == 2


def test_broken_and_failed_listed(campaign):
    root, out = campaign
    assert [b["alias"] for b in out.broken] == ["theta-135_sph"]
    assert "truncated" in out.broken[0]["reason"] or "corrupted" in out.broken[0]["reason"]
    assert [n["alias"] for n in out.not_done] == ["theta-135_fem"]
    skipped = pd.read_csv(out.out_dir / "cases_not_analysed.csv")
    assert set(skipped["state"]) == {"broken", "failed"}
    md = (out.out_dir / "report.md").read_text()
    assert "theta-135_sph.h5" in md and out.broken[0]["reason"][:30] in md
    assert "FloatingPointError: boom" in md


def test_cli(campaign, tmp_path):
    import typer

    root, _ = campaign
    app = typer.Typer()
    app.command()(report)
    app.command("noop")(lambda: None)  # a multi-command app, as in cfrpcut/cli.py
    r = CliRunner().invoke(app, ["report", str(root), "--out", str(tmp_path / "r")])
    assert r.exit_code == 0, r.output
    assert "1 broken result file(s) skipped" in r.output and (tmp_path / "r" / "report.md").is_file()
    r = CliRunner().invoke(app, ["report", str(tmp_path / "nope")])
    assert r.exit_code == 2 and "no such directory" in r.output
    bad = tmp_path / "bad.csv"
    bad.write_text("theta_deg,Fc\n0,1\n")
    r = CliRunner().invoke(app, ["report", str(root), "--measured", str(bad), "--out", str(tmp_path / "r2")])
    assert r.exit_code == 2 and "missing column" in r.output and not (tmp_path / "r2").exists()
    r = CliRunner().invoke(app, ["report", "--help"])
    assert "Example: cfrpcut report results/paper-2d" in r.output


def test_cli_write_failure_is_one_line(campaign, tmp_path, monkeypatch):
    """A full disk (or a file size limit) while writing: one line, exit 2, not a traceback."""
    import typer

    from cfrpcut.report import build

    def boom(*a, **k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(build, "render_markdown", boom)
    root, _ = campaign
    app = typer.Typer()
    app.command()(report)
    app.command("noop")(lambda: None)
    r = CliRunner().invoke(app, ["report", str(root), "--out", str(tmp_path / "r")])
    assert r.exit_code == 2 and r.output.splitlines()[-1].startswith("error: ") \
        and "No space left on device" in r.output.splitlines()[-1], r.output


def test_corrupted_frame_listed_and_skipped(tmp_path):
    """A result whose header and history read fine but whose last frame fails its Fletcher-32
    checksum is found during the analysis: listed as broken with the dataset named, skipped."""
    import h5py

    good = _case("sph", 90.0, name="good")
    bad = _case("sph", 90.0, name="bad", **{"cut.depth_um": 10.0})
    for case in (good, bad):
        scene = build_scene(case)
        _write_case(tmp_path, case, _history(scene, 0.1, 0.05), _sph_frames(scene, 1))
    p = tmp_path / "bad-0123456789ab" / "bad.h5"
    with h5py.File(p, "r") as f:
        info = f["frames/00001/damage"].id.get_chunk_info(0)
    data = bytearray(p.read_bytes())
    for k in range(8):  # flip bytes inside the compressed chunk
        data[info.byte_offset + info.size // 2 + k] ^= 0xFF
    p.write_bytes(bytes(data))
    # a run the solver stopped early (health check) keeps what it had: not a finished case
    stopped = _case("sph", 90.0, name="stopped", **{"cut.depth_um": 12.0})
    _write_case(tmp_path, stopped, _history(build_scene(stopped), 0.1, 0.05),
                summary={"health_failure": "runaway velocity: node 1"})
    out = build_report(tmp_path, out=tmp_path / "rep", plots=False)
    assert list(out.forces["alias"]) == ["good"]
    assert [(n["alias"], n["state"]) for n in out.not_done] == [("stopped", "aborted")]
    assert "runaway velocity" in out.not_done[0]["reason"]
    assert [b["alias"] for b in out.broken] == ["bad"]
    assert "/frames/00001/damage" in out.broken[0]["reason"]
    # `cfrpcut info` reads every frame too: one line naming the dataset, exit 2
    from cfrpcut.cli import app
    r = CliRunner().invoke(app, ["info", str(p)])
    assert r.exit_code == 2 and len(r.output.splitlines()) == 1, r.output
    assert "/frames/00001/damage" in r.output


def test_sensitivity_from_a_real_campaign_file(tmp_path):
    """A campaign file with explicit cases (the sensitivity layout): the base entry changes
    nothing; sensitivity.csv gives each change's ΔF against it at the same θ and method."""
    import yaml

    from cfrpcut.campaign.expand import load_campaign

    base = parse_yaml_text(template_yaml(method="sph", orientation_deg=0, dimension=2))
    (tmp_path / "campaign.yaml").write_text(yaml.safe_dump({
        "version": 1, "name": "sens", "base": base,
        "sweep": {"grid": {"workpiece.fibre_orientation_deg": [0, 90]},
                  "cases": [{"label": "base"},
                            {"label": "light", "materials.matrix.density_kg_per_m3": 1140.0}]}}))
    camp = load_campaign(tmp_path / "campaign.yaml")
    means = {}
    for c in camp.cases:
        th = c.case.workpiece.fibre_orientation_deg
        fc = 0.1 + 0.01 * th / 90 + (0.02 if c.alias.endswith("light") else 0.0)
        means[c.alias] = fc
        d = tmp_path / c.dir_name
        d.mkdir()
        p = write_result(d / f"{c.alias}.h5", config_yaml=case_to_yaml(c.case), provenance={},
                         scene=build_scene(c.case), history=_history(build_scene(c.case), fc, 0.5 * fc))
        (d / "status.json").write_text(json.dumps({"state": "done", "alias": c.alias, "result": p.name}))
    out = build_report(tmp_path, plots=False)
    s = pd.read_csv(out.out_dir / "sensitivity.csv")
    assert len(s) == 2 and set(s["change"]) == {"light"}
    for _, r in s.iterrows():
        assert r["dFc_N_per_mm"] == pytest.approx(0.02, rel=0.02)  # sawtooth means: exact to < 0.1 %
        assert r["dFt_rel"] == pytest.approx(0.01 / r["Ft_base_N_per_mm"], rel=0.02)
    # the comparison/claims stand-in of a tied group is its base case
    assert set(tables.primary_cases(out.forces)["change"]) == {""}
