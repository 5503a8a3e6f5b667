"""`cfrpcut report`: read a campaign directory, analyse every result, write tables, plots, report.md.

```python
from cfrpcut.report.build import build_report
out = build_report("results/paper-2d", measured="forces-measured.csv")   # -> ReportOutcome
print(out.message); out.broken   # [{'alias', 'file', 'reason'}]
```

Each result is read with `results.hdf5.read_result`; a broken one (`ResultFileError`:
truncated, corrupted, incomplete — also a frame failing its checksum during the analysis) is
listed with its file and reason and skipped; cases failed or not yet run in the campaign
store are listed from their `status.json`. The numbers come from the result's `/summary`
when it holds them, otherwise they are computed from `/history` and the frames with the
analysis functions (`cfrpcut.analysis`: steady, surface, quasistatic — the ones the solvers
use for `/summary` — and `cfrpcut.report.chip`); a value that can be neither read nor
computed is left missing (NaN / empty), with a note saying why.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cfrpcut.analysis.surface import DAMAGE_THRESHOLD  # noqa: F401 - part of this module's API
from cfrpcut.report import tables


@dataclass
class ReportOutcome:
    out_dir: Path
    files: list[Path]
    forces: pd.DataFrame
    claims: pd.DataFrame
    broken: list[dict] = field(default_factory=list)
    not_done: list[dict] = field(default_factory=list)
    message: str = ""


# ------------------------------------------------------------------------ the campaign store
def find_cases(campaign_dir: Path) -> tuple[list[dict], list[dict]]:
    """(results to analyse, cases not done). A case directory is a child holding a
    `status.json` or a `config.yaml`; a directory without any case directories is read as a
    plain folder of result files (*.h5)."""
    from cfrpcut.campaign.store import read_status

    todo, not_done = [], []
    case_dirs = sorted(p for p in campaign_dir.iterdir()
                       if p.is_dir() and ((p / "status.json").exists() or (p / "config.yaml").exists()))
    for d in case_dirs:
        s = read_status(d)
        alias = s.get("alias") or d.name
        if s.get("state") != "done" or not s.get("result"):
            log = d / "log.txt"
            not_done.append({"alias": alias, "dir": d.name, "state": s.get("state", "pending"),
                             "reason": s.get("error") or "",
                             "file": f"{d.name}/log.txt" if log.is_file() else ""})
            continue
        todo.append({"alias": alias, "dir": d.name, "path": d / s["result"], "status": s})
    if not case_dirs:
        for p in sorted(campaign_dir.glob("*.h5")):
            if not p.name.endswith(".xdmf.h5"):
                todo.append({"alias": p.stem, "dir": "", "path": p, "status": {}})
    return todo, not_done


def campaign_changes(campaign_dir: Path) -> tuple[dict[str, str], str | None]:
    """({case directory: change}, note) from the campaign's `campaign.yaml` when its sweep has
    explicit cases: the change is the entry's label (or its `path=value` items) and "" for the
    entry that changes nothing beyond the grid point (the base of a sensitivity study).
    ({}, None) without explicit cases; ({}, note) when the campaign file cannot be expanded."""
    from cfrpcut.campaign.spec import LABEL_KEY
    from cfrpcut.config import ConfigError

    f = campaign_dir / "campaign.yaml"
    if not f.is_file():
        return {}, None
    try:
        from cfrpcut.campaign.expand import load_campaign
        from cfrpcut.campaign.store import ORIGIN
        origin = campaign_dir / ORIGIN
        camp = load_campaign(f, origin.read_text(encoding="utf-8").strip() if origin.is_file() else None)
    except (ConfigError, OSError) as e:
        return {}, f"campaign.yaml not expanded (sensitivity not evaluated): {' '.join(str(e).split())}"
    if not camp.spec.sweep.cases:
        return {}, None
    grid = set(camp.spec.sweep.grid)
    entries = [dict(e) for e in camp.spec.sweep.cases]
    out = {}
    for c in camp.cases:
        changed = {k: v for k, v in c.overrides.items() if k not in grid}
        label = next((e.get(LABEL_KEY) for e in entries
                      if {k: v for k, v in e.items() if k != LABEL_KEY} == changed), None)
        out[c.dir_name] = "" if not changed else (str(label) if label else
                                                   "; ".join(f"{k}={v}" for k, v in changed.items()))
    return out, None


def _index_for_paraview(path: Path, echo) -> None:
    """The XDMF index beside a result that has none (written by runs before the runner wrote
    it, cfrpcut.runner.with_xdmf); a result without frames or a read-only folder is noted."""
    from cfrpcut.results.xdmf import write_xdmf, xdmf_path_for

    if xdmf_path_for(path).exists():
        return
    try:
        write_xdmf(path)
    except (OSError, ValueError, KeyError) as e:
        if echo:
            echo(f"no XDMF index for {path.name}: {' '.join(str(e).split())}")
        return
    if echo:
        echo(f"wrote the missing XDMF index beside {path.name}")


# --------------------------------------------------------------------------- one result
def _f(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def _finite(v) -> bool:
    return np.isfinite(_f(v))


def _flag(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)) and v in (0, 1):
        return bool(v)
    return None


def _case_of(res):
    from cfrpcut.config import ConfigError, load_case_text

    try:
        return load_case_text(res.config_yaml, source=f"{res.path}:/config")
    except (ConfigError, ValueError):
        return None


def _frames_or_none(res):
    return res.frames if len(res.frames) else None


def microstructure_group(case) -> str:
    """A digest of the case's physics less its name and layer offset: cases that share it
    differ only in where the fibre layers lie (tables.ensemble_table)."""
    import hashlib
    import json

    d = case.physics_dict()
    d.pop("name", None)
    d["workpiece"].pop("layer_offset_um", None)
    text = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def analyse_result(res, alias: str | None = None, status: dict | None = None) -> tuple[dict, dict]:
    """(row of forces.csv, extras for the plots) from a ResultFile. Raises ResultFileError
    if a frame turns out to be corrupted."""
    from cfrpcut.analysis import steady

    status = status or {}
    s, a, h = res.summary or {}, res.scene_attrs or {}, res.history or {}
    case = _case_of(res)
    notes: list[str] = []
    row: dict[str, Any] = {"alias": alias or (case.name if case else res.path.stem), "file": res.path.name}
    row["method"] = a.get("method") or s.get("method") or (case.method.kind if case else None)
    row["dimension"] = a.get("dimension") or (case.dimension if case else None)
    row["theta_deg"] = _f(a.get("fibre_orientation_deg", case.workpiece.fibre_orientation_deg if case else None))
    row["resolution_um"] = _f(a.get("resolution_um", case.resolution_um if case else None))
    row["scaled_speed_m_per_s"] = _f(s.get("scaled_speed_m_per_s", case.scaled_speed_m_per_s if case else None))
    row["edge_radius_um"] = _f(a.get("edge_radius_um"))
    row["layer_offset_um"] = _f(a.get("layer_offset_um", case.workpiece.layer_offset_um if case else None))
    row["microstructure_group"] = microstructure_group(case) if case else None
    if s.get("solver") not in (None, "sph", "fem"):
        notes.append(f"solver: {s.get('solver')} (no physics in this result)")
    elif s.get("complete_physics") is False:
        notes.append("complete_physics = false in /summary")
    extras: dict[str, Any] = {"alias": row["alias"], "method": row["method"], "theta_deg": row["theta_deg"]}

    # --- forces: /summary, else recomputed from /history with analysis/steady.py
    width_mm = _f(a.get("strip_width_um")) * 1e-3  # 3D: forces of the strip, per its width
    x_um = (np.asarray(h["tool_displacement_m"], dtype=np.float64) * 1e6
            if "tool_displacement_m" in h and len(h["tool_displacement_m"]) >= 2 else None)
    period = _f(a.get("period_along_cut_um"))
    transient = float("nan")
    if "tool_contact_x_um" in a and "tool_start_um" in res.scene and "depth_um" in a:
        transient = steady.default_transient_um(float(a["depth_um"]), float(a["tool_contact_x_um"])
                                                - float(np.asarray(res.scene["tool_start_um"])[0]))
    series: dict[str, np.ndarray] = {}
    for comp in ("Fc", "Ft"):
        if f"{comp}_N_per_mm" in h:
            series[comp] = np.asarray(h[f"{comp}_N_per_mm"], dtype=np.float64)
        elif f"{comp}_N" in h and width_mm > 0:
            series[comp] = np.asarray(h[f"{comp}_N"], dtype=np.float64) / width_mm
    sources = set()
    window = None
    for comp in ("Fc", "Ft"):
        from_summary = {}
        for stat in ("mean", "std", "sem"):
            k = f"{comp}_{stat}_N_per_mm"
            if _finite(s.get(k)):
                from_summary[stat] = _f(s[k])
            elif _finite(s.get(f"{comp}_{stat}_N")) and width_mm > 0:
                from_summary[stat] = _f(s[f"{comp}_{stat}_N"]) / width_mm
        stats = None  # computed whenever the history allows (the plots show its window)
        if comp in series and x_um is not None and period > 0 and np.isfinite(transient):
            try:
                stats = steady.steady_stats(x_um, series[comp], period, transient)
            except ValueError as e:
                notes.append(f"{comp} steady statistics: {e}")
        for stat in ("mean", "std", "sem"):
            k = f"{comp}_{stat}_N_per_mm"
            if stat in from_summary:
                row[k] = from_summary[stat]
                sources.add("summary")
            elif stats is not None and np.isfinite(getattr(stats, stat)):
                row[k] = float(getattr(stats, stat))
                sources.add("history")
            else:
                row[k] = float("nan")
        if stats is not None and comp == "Fc":
            extras["Fc_blocks"] = stats  # the plot draws the p-block means the test compares
        if stats is not None and (len(from_summary) < 3 or comp == "Fc"):
            row["steady_n_blocks"] = stats.n_blocks
            if stats.n_blocks > 0:
                window = (stats.window_start_um, stats.window_end_um)
            else:
                notes.append(f"{comp}: no whole p-block after the transient (cut too short)")
    row["force_source"] = "+".join(sorted(sources)) or None
    if not sources:
        notes.append("no steady force in /summary or /history")
    if _finite(s.get("steady_n_blocks")):
        row["steady_n_blocks"] = _f(s["steady_n_blocks"])
    if window is None and isinstance(s.get("steady_window_um"), list) and len(s["steady_window_um"]) == 2:
        window = tuple(float(v) for v in s["steady_window_um"])
    if window is None and _finite(s.get("Fc_window_start_um")) and _finite(s.get("Fc_window_end_um")):
        window = (_f(s["Fc_window_start_um"]), _f(s["Fc_window_end_um"]))
    row["steady"] = _flag(s.get("steady", s.get("steady_forces")))
    if row["steady"] is None and "Fc" in series and x_um is not None and period > 0 and np.isfinite(transient):
        row["steady"] = bool(steady.steadiness(x_um, series["Fc"], period, transient).steady)
    extras.update(x_um=x_um, series=series, window=window)

    # --- size and time
    row["run_time_s"] = _f(s.get("run_time_s", res.provenance.get("wall_time_s", status.get("run_time_s"))))
    row["n_nodes"] = _f(s.get("n_nodes"))
    row["n_steps"] = _f(s.get("n_steps", res.provenance.get("steps")))

    # --- quasi-static flags: /summary, else from the energies in /history
    qs_keys = ("ke_over_ie", "ke_over_ie_mean", "ke_over_ie_share_above_limit", "viscous_ratio",
               "energy_balance_error", "ke_ok", "viscous_ok", "quasi_static")
    if all(k not in s for k in ("ke_over_ie", "quasi_static")) and h:
        try:
            from cfrpcut.analysis.quasistatic import quasi_static
            w0 = int(np.searchsorted(x_um, window[0])) if (window and x_um is not None) else 0
            q = quasi_static(h, w0)
            s = {**s, **q.as_dict()}
            if not np.isfinite(q.energy_balance_error):
                notes.append("energy balance not evaluated: the history has no external work")
        except (KeyError, ValueError, IndexError) as e:
            notes.append(f"quasi-static flags not evaluated: {' '.join(str(e).split())}")
    for k in qs_keys:
        row[k] = _flag(s.get(k)) if k in ("ke_ok", "viscous_ok", "quasi_static") else _f(s.get(k))
    if s.get("quasi_static_samples", 2) < 2:  # the cut ended within the transient: no verdict
        for k in ("ke_ok", "viscous_ok", "quasi_static"):
            row[k] = None
        notes.append("quasi-static flags not evaluated: the cut ended within the transient")
    if not np.isfinite(row["energy_balance_error"]):
        row["energy_balance_error"] = _f(s.get("energy_residual_ratio"))

    # --- surface, damage depth, chip: /summary, else the frames
    for k in ("bouncing_back_um", "bouncing_back_mean_um", "bouncing_back_std_um", "actual_depth_of_cut_um",
              "surface_origin_um", "surface_origin_mean_um", "recovery_drift_um", "recovery_drift_se_um"):
        row[k] = _f(s.get(k))
    row["recovery_converged"] = _flag(s.get("recovery_converged"))
    row["damage_depth_um"] = _f(s.get("damage_depth_um", s.get("failed_element_depth_um")))
    row["damage_depth_kind"] = ((s.get("damage_depth_kind") or "summary") if np.isfinite(row["damage_depth_um"])
                                else None)
    row["damage_depth_entry_um"] = _f(s.get("damage_depth_entry_um"))
    row["damage_depth_far_end_um"] = _f(s.get("damage_depth_far_end_um"))
    for k in ("failed_element_depth_um", "debond_longest_um", "debond_depth_um"):  # FEM only
        row[k] = _f(s.get(k))
    row["fibre_layers_failed"] = row["fibre_bending_share"] = float("nan")  # from the frames (_fibre_layers)
    row["chip_morphology"] = s.get("chip_morphology")
    row["chip_largest_fraction"] = _f(s.get("chip_largest_fraction"))
    row["chip_n_fragments"] = _f(s.get("chip_n_fragments"))
    frames = _frames_or_none(res)
    if frames is not None:
        _analyse_frames(res, row, notes, extras)
    else:
        notes.append("no frames: surface, damage depth and chip not measured")
    row["notes"] = "; ".join(notes) or None
    return row, extras


def _analyse_frames(res, row: dict, notes: list[str], extras: dict) -> None:
    """Fill the missing surface / damage / chip values from the frames (SPH: particles;
    FEM: frames with `elements` and `element_alive`)."""
    from cfrpcut.results.hdf5 import ResultFileError

    frames = res.frames
    last = frames[len(frames) - 1]
    extras["last_frame"] = last
    extras["tool_outline_um"] = res.scene.get("tool_outline_um")
    try:
        from cfrpcut.analysis.surface import tool_x_of_frame_um
        extras["tool_xy_um"] = (tool_x_of_frame_um(last, res.scene),
                                float(np.asarray(res.scene["tool_start_um"])[1]))
    except (KeyError, IndexError):
        extras["tool_xy_um"] = None
    method = row["method"]
    try:
        if method == "sph":
            _frames_sph(res, row, last, notes)
        elif method == "fem":
            _frames_fem(res, row, last, notes)
    except ResultFileError:
        raise
    except (KeyError, ValueError, IndexError) as e:
        notes.append(f"frame analysis: {type(e).__name__}: {' '.join(str(e).split())}")


def _frames_sph(res, row, last, notes) -> None:
    from cfrpcut.analysis import surface
    from cfrpcut.report import chip

    a, frames = res.scene_attrs, res.frames
    need_bb = not np.isfinite(row["bouncing_back_um"])
    need_spread = not np.isfinite(row["bouncing_back_mean_um"])
    anchor0 = surface.frame_anchor(frames[0], a)  # the fixed bottom layer (frame_anchor)
    uncut0 = surface.uncut_mask(frames[0], a)
    start0 = surface.start_heights_um(frames[0], a, 0.5 * float(a["resolution_um"]))
    need_origin = not np.isfinite(row["surface_origin_mean_um"])
    need_drift = "recovery_drift_um" not in (res.summary or {})  # NaN there is the run's answer
    if need_bb or need_spread or need_origin or need_drift or row["recovery_converged"] is None:
        travel, ys, bbs, origins, m = [], [], [], [], None
        for i in range(len(frames)):
            fr = frames[i] if i < len(frames) - 1 else last
            m = surface.measure_sph_frame(fr, res.scene, a, anchor=anchor0, uncut=uncut0, start_heights=start0)
            travel.append(surface.tool_x_of_frame_um(fr, res.scene))
            ys.append(m.mean_surface_um if m.valid else float("nan"))
            if m.valid:
                bbs.append(m.bouncing_back_um)
                origins.append(m.origin_um)
        if need_spread and bbs:  # as analysis.monitor.run_measures
            row["bouncing_back_mean_um"], row["bouncing_back_std_um"] = surface.spread(bbs)
        if need_origin and origins:
            row["surface_origin_um"], row["surface_origin_mean_um"] = origins[-1], surface.spread(origins)[0]
        if need_bb:
            if m is not None and m.valid:
                row["bouncing_back_um"] = m.bouncing_back_um
                row["actual_depth_of_cut_um"] = m.actual_depth_of_cut_um
            else:
                notes.append("bouncing back: the last frame's measuring window is not valid "
                             "(not yet machined or empty)")
        if row["recovery_converged"] is None:
            row["recovery_converged"] = surface.recovery_converged(travel, ys)
        if need_drift:
            row["recovery_drift_um"], row["recovery_drift_se_um"] = surface.recovery_drift(travel, ys)
    if not np.isfinite(row["damage_depth_um"]):
        if "damage" in last:
            from cfrpcut.analysis.monitor import SPH_DAMAGE_KIND
            (row["damage_depth_um"], row["damage_depth_entry_um"],
             row["damage_depth_far_end_um"]) = surface.damage_depths_sph_frame(
                last, a, anchor=anchor0)
            row["damage_depth_kind"] = SPH_DAMAGE_KIND
        else:
            notes.append("damage depth: the frames hold no damage field")
    _fibre_layers(res, row)
    if row["chip_morphology"] is None:
        if "phase" in last:
            c = chip.morphology_sph_frame(res.frames[0], last, res.scene, a)
            row["chip_morphology"] = c.morphology
            row["chip_largest_fraction"] = float(np.max(c.fractions)) if len(c.fractions) else float("nan")
            row["chip_n_fragments"] = c.n_fragments
        else:
            notes.append("chip: the frames hold no phase field")


def _fibre_layers(res, row, elements=None) -> None:
    """`fibre_layers_failed`, `fibre_bending_share` from the frames (analysis/fibre_failure.py)."""
    from cfrpcut.analysis.fibre_failure import first_failures_of_frames
    lf = first_failures_of_frames(res.frames, res.scene_attrs, elements, res.scene)
    if lf is not None:
        row["fibre_layers_failed"], row["fibre_bending_share"] = float(lf.n_failed), lf.share_below


def _frames_fem(res, row, last, notes) -> None:
    """FEM frames need `elements` (ne, k) and `element_alive` (ne,) (the assumption of
    docs/analysis.md "ParaView"); without them nothing is measured and a note says so. The
    run's /summary values are the ones to use; these are for result files written before the
    solver measured them. The cohesive and tie links that connect the micro zone's layers to
    the bulk (analysis.surface.measure_fem_frame) are used where the frame stores them
    (`links`, `links_intact`), as the run's monitor does; older frames lack them, and a note
    says the measure went without."""
    from cfrpcut.analysis import surface
    from cfrpcut.report import chip

    a = res.scene_attrs
    el = last.get("elements", res.scene.get("elements"))
    ea = last.get("element_alive")
    if el is None or ea is None:
        notes.append("FEM frames without elements/element_alive: surface, failed-element depth and chip "
                     "not measured")
        return
    el = np.asarray(el, dtype=np.int64)
    ea = np.asarray(ea, bool)
    last = {**dict(last), "elements": el, "element_alive": ea}  # the mesh may sit in /scene
    first = res.frames[0]
    anchor0 = surface.frame_anchor({**dict(first), "elements": el}, a) if "element_alive" in first else None
    pos0 = np.asarray(first["position_m"], dtype=np.float64)[:, :2] * 1e6
    pos = np.asarray(last["position_m"], dtype=np.float64)[:, :2] * 1e6
    h = float(a["resolution_um"])
    y_cut = float(a["cutting_plane_y_um"])
    xl, xa = last.get("links"), last.get("links_intact")  # the cohesive and tie links, where stored
    if not np.isfinite(row["damage_depth_um"]):
        from cfrpcut.analysis.monitor import FEM_DAMAGE_KIND
        (row["damage_depth_um"], row["damage_depth_entry_um"],
         row["damage_depth_far_end_um"]) = surface.damage_depths_fem_frame(
            last, a, xl, xa, element_alive0=first.get("element_alive"), anchor=anchor0)
        row["damage_depth_kind"] = FEM_DAMAGE_KIND
        notes.append("FEM damage depth and surface from the frames"
                     + ("" if xl is not None else ", without the cohesive/tie links"))
    if not np.isfinite(row["failed_element_depth_um"]) and "element_alive" in first:
        # as fem.method.failed_element_depths_um: the elements alive at the start, deleted since
        row["failed_element_depth_um"] = surface.deleted_element_depths_um(
            pos0, el, np.asarray(first["element_alive"], bool) & ~ea, y_cut, surface.cut_start_um(a))[0]
    if not np.isfinite(row["debond_longest_um"]):
        from cfrpcut.analysis.debond import debonding_of_frames
        db = debonding_of_frames(first, last, y_cut)
        if db is not None:
            row["debond_longest_um"], row["debond_depth_um"] = db.longest_um, db.depth_um
    _fibre_layers(res, row, el)
    live_nodes = np.zeros(pos.shape[0], bool)
    live_nodes[np.unique(el[ea])] = True
    anchor = live_nodes & (pos[:, 1] <= pos[live_nodes, 1].min() + h)
    tool_x = surface.tool_x_of_frame_um(last, res.scene)
    tool_y = float(np.asarray(res.scene["tool_start_um"])[1])
    need_bb, need_origin = not np.isfinite(row["bouncing_back_um"]), not np.isfinite(row["surface_origin_um"])
    if need_bb or need_origin:
        m = surface.measure_fem_frame(last, res.scene, a, xl, xa, anchor=anchor0, uncut=surface.uncut_mask(first, a),
                                      start_heights=surface.start_heights_um(first, a, 0.0))
        if not m.valid:
            notes.append("bouncing back: the last frame's measuring window is not valid")
        elif need_bb:
            row["bouncing_back_um"], row["actual_depth_of_cut_um"] = m.bouncing_back_um, m.actual_depth_of_cut_um
        if m.valid and need_origin:
            row["surface_origin_um"] = m.origin_um
    if row["chip_morphology"] is None:
        masses = np.asarray(last["node_mass_kg"], dtype=np.float64) if "node_mass_kg" in last else None
        if masses is None:
            notes.append("chip: FEM frames without node_mass_kg (lumped masses)")
        else:
            if xl is not None:   # the tie and the intact cohesive elements connect the layers
                _, _, el, ea = surface.fem_links(last, xl, xa)
            c = chip.morphology_fem(pos0, pos, masses, el, ea, anchor, element_size_um=h,
                                    cutting_plane_y_um=y_cut, top_um=0.0, tool_x_um=tool_x, tool_y_um=tool_y,
                                    tool_geom_um=np.asarray(res.scene["tool_geom_um"], dtype=np.float64))
            row["chip_morphology"] = c.morphology
            row["chip_largest_fraction"] = float(np.max(c.fractions)) if len(c.fractions) else float("nan")
            row["chip_n_fragments"] = c.n_fragments


# ------------------------------------------------------------------------------ the report
def build_report(campaign_dir, measured=None, out=None, plots: bool = True, echo=None) -> ReportOutcome:
    """Analyse every case of `campaign_dir` and write the report into `out`
    (default CAMPAIGN_DIR/report). `measured`: a CSV path (tables.read_measured) or None.
    Raises FileNotFoundError / NotADirectoryError for a missing campaign directory and
    tables.MeasuredError for a bad measured CSV (before anything is written)."""
    from cfrpcut.report import claims as rc
    from cfrpcut.results.hdf5 import ResultFileError, read_result

    root = Path(campaign_dir)
    if not root.exists():
        raise FileNotFoundError(f"{root}: no such directory")
    if not root.is_dir():
        raise NotADirectoryError(f"{root}: not a directory")
    meas = tables.read_measured(measured) if measured is not None else None
    out_dir = Path(out) if out is not None else root / "report"
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"{out_dir}: the report's output path exists and is not a directory")
    todo, not_done = find_cases(root)
    changes, camp_note = campaign_changes(root)
    rows, extras, broken = [], [], []
    for c in todo:
        try:
            res = read_result(c["path"])
            aborted = (res.summary or {}).get("health_failure")
            if aborted:  # the solver stopped early and kept what it had: not a finished case
                not_done.append({"alias": c["alias"], "dir": c["dir"], "state": "aborted",
                                 "file": str(Path(c["dir"]) / c["path"].name) if c["dir"] else c["path"].name,
                                 "reason": f"health_failure: {' '.join(str(aborted).split())}"})
                continue
            row, ex = analyse_result(res, c["alias"], c["status"])
        except ResultFileError as e:
            broken.append({"alias": c["alias"], "dir": c["dir"], "state": "broken",
                           "file": str(Path(c["dir"]) / c["path"].name) if c["dir"] else c["path"].name,
                           "reason": e.reason})
            if echo:
                echo(f"skipped {e.path}: {e.reason}")
            continue
        row["dir"] = c["dir"]
        row["change"] = changes.get(c["dir"]) if changes else None
        rows.append(row)
        extras.append(ex)
        _index_for_paraview(c["path"], echo)
    forces = tables.forces_frame(rows)
    comparison = tables.comparison_table(forces)
    claims = rc.evaluate_claims(forces, meas)
    speed = tables.speed_vs_error_table(forces, meas)
    out_dir.mkdir(parents=True, exist_ok=True)
    # every file is written into a temporary folder beside out_dir, then moved in, report.md
    # last: an interrupted or failed report leaves the previous one (or nothing), never a mix
    work = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".tmp", dir=out_dir.parent))
    try:
        files = [tables.write_csv(forces, work / "forces.csv"), tables.write_forces_h5(forces, work / "forces.h5"),
                 tables.write_csv(comparison, work / "comparison.csv"),
                 tables.write_csv(claims, work / "paper_claims.csv"),
                 tables.write_csv(speed, work / "speed_vs_error.csv")]
        merr = None
        if meas is not None:
            merr = tables.measured_error_table(forces, meas)
            files.append(tables.write_csv(merr, work / "measured_error.csv"))
        sens = tables.sensitivity_table(forces)
        if len(sens):
            files.append(tables.write_csv(sens, work / "sensitivity.csv"))
        order = tables.resolution_order_table(forces)
        if len(order):
            files.append(tables.write_csv(order, work / "resolution_order.csv"))
        ens = tables.ensemble_table(forces)
        if len(ens):
            files.append(tables.write_csv(ens, work / "ensemble.csv"))
        skipped = pd.DataFrame(not_done + broken, columns=["alias", "dir", "state", "file", "reason"])
        files.append(tables.write_csv(skipped, work / "cases_not_analysed.csv"))
        figs: dict[str, Any] = {}
        if plots:
            try:
                import matplotlib  # noqa: F401 - the optional 'plot' extra
            except ImportError:
                camp_note = "; ".join(filter(None, [camp_note, "plots skipped: matplotlib is not installed "
                                                    "(pip install 'cfrpcut[plot]')"]))
                if echo:
                    echo("note: plots skipped (matplotlib is not installed: pip install 'cfrpcut[plot]')")
            else:
                from cfrpcut.report import plots as rp
                figs = rp.all_plots(work, forces, extras, speed, meas)
                files += [p for v in figs.values() for p in (v if isinstance(v, list) else [v]) if p is not None]
        md = render_markdown(root, forces, comparison, claims, speed, merr, not_done, broken, figs, work,
                             sens, camp_note, order, ens)
        (work / "report.md").write_text(md, encoding="utf-8")
        files.append(work / "report.md")
        files = _move_into(work, out_dir, files)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    n_h = int((claims["status"] == rc.HOLDS).sum()) if len(claims) else 0
    n_f = int((claims["status"] == rc.FAILS).sum()) if len(claims) else 0
    n_n = int((claims["status"] == rc.NOT_EVALUATED).sum()) if len(claims) else 0
    msg = (f"report of {len(rows)} case(s) in {out_dir}: {len(broken)} broken result file(s) skipped, "
           f"{len(not_done)} case(s) not done; claims: {n_h} hold, {n_f} fail, {n_n} not evaluated")
    return ReportOutcome(out_dir, files, forces, claims, broken, not_done, msg)


def _move_into(work: Path, out_dir: Path, files: list[Path]) -> list[Path]:
    """Move the report's files from `work` into `out_dir` (os.replace each: every file whole),
    report.md last and the old one removed first; the report's own outputs of an earlier run
    that this one did not write (measured_error.csv without --measured, plots of cases gone)
    are removed. Returns the files' final paths."""
    new = {p.relative_to(work) for p in files}
    (out_dir / "report.md").unlink(missing_ok=True)
    for stale in [*_OPTIONAL_TABLES, *[p.relative_to(out_dir) for p in (out_dir / "plots").glob("*.png")]]:
        if Path(stale) not in new:
            (out_dir / stale).unlink(missing_ok=True)
    for rel in sorted(new, key=lambda r: r == Path("report.md")):
        (out_dir / rel).parent.mkdir(parents=True, exist_ok=True)
        os.replace(work / rel, out_dir / rel)
    return [out_dir / p.relative_to(work) for p in files]


# tables written only in some runs of the report
_OPTIONAL_TABLES = ("measured_error.csv", "sensitivity.csv", "resolution_order.csv", "ensemble.csv")


def render_markdown(root, forces, comparison, claims, speed, merr, not_done, broken, figs, out_dir,
                    sens=None, camp_note=None, order=None, ens=None) -> str:
    md = tables.markdown_table

    def rel(p):
        return Path(p).relative_to(out_dir).as_posix()

    L = [f"# cfrpcut report: {root.name}", "",
         f"{len(forces)} case(s) analysed, {len(broken)} broken result file(s), {len(not_done)} case(s) "
         f"failed or not run. Forces are steady-window means per mm of width (N/mm); "
         f"'—' marks a value the result does not hold and that could not be computed. "
         f"Tables: `forces.csv` / `forces.h5`, `comparison.csv`, `paper_claims.csv`, "
         f"`speed_vs_error.csv`{', `measured_error.csv`' if merr is not None else ''}.", ""]
    if broken or not_done:
        L += ["## Cases not analysed", "",
              md(pd.DataFrame(not_done + broken), ["alias", "state", "file", "reason"]), ""]
    L += ["## Forces", "",
          md(forces, ["alias", "method", "dimension", "theta_deg", "resolution_um", "Fc_mean_N_per_mm",
                      "Fc_sem_N_per_mm", "Ft_mean_N_per_mm", "Ft_sem_N_per_mm", "steady", "force_source",
                      "run_time_s", "n_nodes"]), "",
          "### Surface, damage, chip, quasi-statics", "",
          md(forces, ["alias", "bouncing_back_um", "bouncing_back_mean_um", "bouncing_back_std_um",
                      "actual_depth_of_cut_um", "recovery_converged", "recovery_drift_um", "surface_origin_mean_um",
                      "damage_depth_um", "debond_longest_um", "chip_morphology", "chip_largest_fraction",
                      "ke_over_ie", "energy_balance_error", "quasi_static"]), ""]
    notes = forces[forces["notes"].notna()] if len(forces) else forces
    if len(notes):
        L += ["Notes:", ""] + [f"- `{r['alias']}`: {r['notes']}" for _, r in notes.iterrows()] + [""]
    if "forces_vs_theta" in figs and figs["forces_vs_theta"]:
        L += [f"![Fc and Ft against θ]({rel(figs['forces_vs_theta'])})", ""]
    L += ["## FEM against SPH", "",
          "Difference SPH − FEM; ratio SPH / FEM only where the FEM value exceeds 5 % of the SPH value.", "",
          md(comparison, ["dimension", "theta_deg", "Fc_sph_N_per_mm", "Fc_fem_N_per_mm", "Fc_diff_N_per_mm",
                          "Fc_ratio_sph_over_fem", "Ft_sph_N_per_mm", "Ft_fem_N_per_mm", "Ft_diff_N_per_mm",
                          "Ft_ratio_sph_over_fem"]), ""]
    L += ["## The paper's claims", "",
          "Evaluated, never tuned to; a claim without its inputs is 'not evaluated'.", "",
          md(claims, ["claim", "dimension", "theta_deg", "statement", "our_value", "paper_value", "unit",
                      "status", "detail"]), ""]
    if merr is not None:
        L += ["## Against the measured forces", "", md(merr), ""]
    if sens is not None and len(sens):
        L += ["## Sensitivity", "", "Each change against the base case (the entry that changes nothing) "
              "at the same method, dimension and θ.", "",
              md(sens, ["method", "dimension", "theta_deg", "change", "dFc_N_per_mm", "dFc_rel",
                        "dFt_N_per_mm", "dFt_rel", "dFt_sem_N_per_mm"]), ""]
    if ens is not None and len(ens):
        L += ["## Over microstructures", "", "Cases that differ only in the layer offset: the mean "
              "of their steady means, the standard error from the scatter between them, and the rms "
              "of their own standard errors (`ensemble.csv`).", "",
              md(ens, ["method", "dimension", "theta_deg", "resolution_um", "n_cases", "Fc_mean_N_per_mm",
                       "Fc_sem_N_per_mm", "Fc_sem_within_rms_N_per_mm", "Ft_mean_N_per_mm",
                       "Ft_sem_N_per_mm", "Ft_sem_within_rms_N_per_mm"]), ""]
    if camp_note:
        L += [f"Note: {camp_note}", ""]
    L += ["## Speed against error", "",
          md(speed, ["alias", "run_time_s", "n_nodes", "n_steps", "reference", "Fc_error_ref_rel",
                     "Ft_error_ref_rel", "Fc_error_measured_rel", "Ft_error_measured_rel"]), ""]
    if figs.get("speed_vs_error"):
        L += [f"![speed against error]({rel(figs['speed_vs_error'])})", ""]
    if order is not None and len(order):
        L += ["### Resolution order", "",
              "From the three finest resolutions of each sweep (Celik et al. 2008): order, Richardson "
              "value and GCI only where the differences shrink monotonically and stand out of twice "
              "their standard errors (`resolution_order.csv`).", "",
              md(order, ["method", "dimension", "theta_deg", "scaled_speed_m_per_s", "component",
                         "h1_um", "h2_um", "h3_um",
                         "value1_N_per_mm", "value2_N_per_mm", "value3_N_per_mm", "kind", "order",
                         "extrapolated_N_per_mm", "gci_fine"]), ""]
    hist, snaps = figs.get("histories") or [], figs.get("snapshots") or []
    if hist or snaps:
        L += ["## Per case", ""]
        for p in hist:
            L += [f"![force history]({rel(p)})", ""]
        for p in snaps:
            L += [f"![field snapshot]({rel(p)})", ""]
    return "\n".join(L)


__all__ = ["build_report", "analyse_result", "find_cases", "ReportOutcome", "DAMAGE_THRESHOLD"]
