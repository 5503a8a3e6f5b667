"""Report tables: forces per case, FEM vs SPH, measured forces, speed against error (docs/report.md).

Pure functions of pandas DataFrames (no file reading except `read_measured`, no plotting).
A missing value is NaN (numbers) or None (flags, classes), never a guess; every table keeps
the aliases of the cases it was computed from so a reader can trace each number.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from cfrpcut.analysis.convergence import observed_order

# issue 7: the FEM/SPH ratio is reported only where the FEM value exceeds 5 % of the SPH
# value (a near-zero FEM force, e.g. lost contact after element deletion, makes it meaningless)
RATIO_MIN_FRACTION = 0.05

#: forces.csv columns, in order, with their units ("" = dimensionless / text)
FORCE_COLUMNS: dict[str, str] = {
    "alias": "", "dir": "", "file": "", "method": "", "dimension": "", "theta_deg": "deg",
    "resolution_um": "um", "scaled_speed_m_per_s": "m/s",
    "layer_offset_um": "um", "microstructure_group": "",
    "Fc_mean_N_per_mm": "N/mm", "Fc_std_N_per_mm": "N/mm", "Fc_sem_N_per_mm": "N/mm",
    "Ft_mean_N_per_mm": "N/mm", "Ft_std_N_per_mm": "N/mm", "Ft_sem_N_per_mm": "N/mm",
    "steady_n_blocks": "", "steady": "", "force_source": "",
    "bouncing_back_um": "um", "bouncing_back_mean_um": "um", "bouncing_back_std_um": "um",
    "actual_depth_of_cut_um": "um", "recovery_converged": "",
    "recovery_drift_um": "um", "recovery_drift_se_um": "um",
    "surface_origin_um": "um", "surface_origin_mean_um": "um",
    "edge_radius_um": "um", "damage_depth_um": "um", "damage_depth_kind": "", "damage_depth_entry_um": "um",
    "damage_depth_far_end_um": "um",
    "failed_element_depth_um": "um", "debond_longest_um": "um", "debond_depth_um": "um",
    "fibre_layers_failed": "", "fibre_bending_share": "",
    "chip_morphology": "", "chip_largest_fraction": "", "chip_n_fragments": "",
    "run_time_s": "s", "n_nodes": "", "n_steps": "",
    "ke_over_ie": "", "ke_over_ie_mean": "", "ke_over_ie_share_above_limit": "",
    "viscous_ratio": "", "energy_balance_error": "",
    "ke_ok": "", "viscous_ok": "", "quasi_static": "",
    "reference": "", "change": "", "notes": "",
}


def forces_frame(rows: list[dict]) -> pd.DataFrame:
    """The forces table from per-case rows (missing keys become NaN / None), sorted by
    dimension, method, θ, resolution."""
    df = pd.DataFrame([{k: r.get(k) for k in FORCE_COLUMNS} for r in rows], columns=list(FORCE_COLUMNS))
    for k, unit in FORCE_COLUMNS.items():
        if unit and k not in ("method",):
            df[k] = pd.to_numeric(df[k], errors="coerce").astype(float)
    for k in ("steady_n_blocks", "n_nodes", "n_steps", "chip_largest_fraction", "chip_n_fragments",
              "ke_over_ie", "ke_over_ie_mean", "ke_over_ie_share_above_limit", "viscous_ratio",
              "energy_balance_error"):
        df[k] = pd.to_numeric(df[k], errors="coerce").astype(float)
    if len(df):
        df = df.sort_values(["dimension", "method", "theta_deg", "resolution_um", "alias"],
                            kind="stable", na_position="last").reset_index(drop=True)
    return mark_references(df)


# ----------------------------------------------------------------------- sweep references
def mark_references(df: pd.DataFrame) -> pd.DataFrame:
    """Column `reference`: the alias of the finest case of each sweep group (same method,
    dimension, θ): the smallest resolution, then the lowest scaled speed (the most
    quasi-static). When several cases tie for it (a sensitivity study: same resolution and
    speed, other physics changed) the group has no reference (None): an 'error' against an
    arbitrary one of them would be a sensitivity, not an error."""
    df = df.copy()
    df["reference"] = None
    if not len(df):
        return df
    for _, g in df.groupby(["method", "dimension", "theta_deg"], dropna=False, sort=False):
        key = g[["resolution_um", "scaled_speed_m_per_s"]].fillna(np.inf)
        best = key.sort_values(["resolution_um", "scaled_speed_m_per_s"]).iloc[0]
        ties = g[(key["resolution_um"] == best["resolution_um"])
                 & (key["scaled_speed_m_per_s"] == best["scaled_speed_m_per_s"])]
        if len(ties) == 1:
            df.loc[g.index, "reference"] = ties["alias"].iloc[0]
    return df


def primary_cases(df: pd.DataFrame) -> pd.DataFrame:
    """One case per (method, dimension, θ) for comparisons and claims: the sweep reference,
    or for a group without one (ties) the first alias in sort order, noted in `chosen_from`."""
    out = []
    for _, g in df.groupby(["method", "dimension", "theta_deg"], dropna=False, sort=True):
        ref = g["reference"].dropna()
        base = g[g["change"] == ""] if "change" in g else g.iloc[0:0]
        if len(ref):
            row = g[g["alias"] == ref.iloc[0]].iloc[0].copy()
            row["chosen_from"] = f"reference of {len(g)} case(s)"
        elif len(base) == 1:
            row = base.iloc[0].copy()
            row["chosen_from"] = f"base case of {len(g)} case(s)"
        else:
            row = g.sort_values("alias").iloc[0].copy()
            row["chosen_from"] = f"first alias of {len(g)} tied case(s)"
        out.append(row)
    return pd.DataFrame(out).reset_index(drop=True) if out else df.assign(chosen_from=[]).iloc[0:0]


def pick(primary: pd.DataFrame, method: str, dimension, theta: float):
    """The primary row of (method, dimension, θ), or None."""
    if not len(primary):
        return None
    m = primary[(primary["method"] == method) & (primary["dimension"] == dimension)
                & np.isclose(primary["theta_deg"].astype(float), float(theta))]
    return None if m.empty else m.iloc[0]


# ------------------------------------------------------------------------------ comparison
def ratio_if_meaningful(sph: float, fem: float) -> float:
    """SPH/FEM where |FEM| > 5 % of |SPH| (issue 7), else NaN; NaN when either is missing."""
    if not (np.isfinite(sph) and np.isfinite(fem)):
        return float("nan")
    if abs(fem) > RATIO_MIN_FRACTION * abs(sph) and fem != 0.0:
        return float(sph / fem)
    return float("nan")


def comparison_table(forces: pd.DataFrame) -> pd.DataFrame:
    """FEM vs SPH per (dimension, θ): both steady means, difference SPH − FEM, ratio SPH/FEM
    (only where the FEM value is more than 5 % of the SPH value), combined standard error."""
    prim = primary_cases(forces)
    rows = []
    keys = sorted({(d, float(t)) for d, t in zip(prim.get("dimension", []), prim.get("theta_deg", []))
                   if np.isfinite(float(t))})
    for dim, theta in keys:
        s, f = pick(prim, "sph", dim, theta), pick(prim, "fem", dim, theta)
        row = {"dimension": dim, "theta_deg": theta,
               "sph_alias": None if s is None else s["alias"], "fem_alias": None if f is None else f["alias"]}
        for comp in ("Fc", "Ft"):
            vs = float("nan") if s is None else float(s[f"{comp}_mean_N_per_mm"])
            vf = float("nan") if f is None else float(f[f"{comp}_mean_N_per_mm"])
            es = float("nan") if s is None else float(s[f"{comp}_sem_N_per_mm"])
            ef = float("nan") if f is None else float(f[f"{comp}_sem_N_per_mm"])
            row[f"{comp}_sph_N_per_mm"] = vs
            row[f"{comp}_fem_N_per_mm"] = vf
            row[f"{comp}_diff_N_per_mm"] = vs - vf  # NaN if either is missing
            row[f"{comp}_diff_sem_N_per_mm"] = math.hypot(es, ef)
            row[f"{comp}_ratio_sph_over_fem"] = ratio_if_meaningful(vs, vf)
        rows.append(row)
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------------- measured
MEASURED_UNITS = {"N/mm": 1.0, "N/m": 1e-3}  # per-width units → N/mm; "N" needs width_mm


class MeasuredError(ValueError):
    """A measured-forces CSV that cannot be used; str() is one line naming the file and row."""


def read_measured(path) -> pd.DataFrame:
    """Measured forces (docs/report.md): columns theta_deg, Fc, Ft, unit, width_mm.

    unit "N/mm" or "N/m" (per width of cut; width_mm ignored) or "N" (a force over the
    width width_mm, divided by it). Several rows at one θ (repeats) are averaged and counted.
    Returns theta_deg, Fc_N_per_mm, Ft_N_per_mm, n_measurements.
    """
    path = Path(path)
    try:
        # index_col=False: a row with more fields than the header is an error, never a shift
        # of its values into the index (pandas warns, and the warning is made an error)
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)
            raw = pd.read_csv(path, comment="#", skipinitialspace=True, index_col=False)
    except pd.errors.ParserWarning:
        raise MeasuredError(f"{path}: a row has more fields than the header "
                            f"(theta_deg, Fc, Ft, unit, width_mm)") from None
    except FileNotFoundError:
        raise MeasuredError(f"{path}: no such file") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as e:
        raise MeasuredError(f"{path}: not a readable CSV ({' '.join(str(e).split())})") from None
    raw.columns = [str(c).strip() for c in raw.columns]
    aliases = {"theta": "theta_deg", "θ": "theta_deg", "width": "width_mm"}
    named = [aliases.get(c, c) for c in raw.columns]
    # pandas reads a repeated header "Fc" as "Fc.1"; θ given as theta and theta_deg is one too
    twice = sorted({c for c in named if named.count(c) > 1}
                   | {c.rsplit(".", 1)[0] for c in named
                      if c.rsplit(".", 1)[0] in named and c.rsplit(".", 1)[-1].isdigit()})
    if twice:
        raise MeasuredError(f"{path}: column(s) {', '.join(twice)} given twice")
    raw.columns = named
    missing = [c for c in ("theta_deg", "Fc", "Ft", "unit") if c not in raw.columns]
    if missing:
        raise MeasuredError(f"{path}: missing column(s) {', '.join(missing)} (need theta_deg, Fc, Ft, unit, "
                            f"width_mm)")
    if "width_mm" not in raw.columns:
        raw["width_mm"] = np.nan
    out = []
    for i, r in raw.iterrows():
        line = i + 2  # header is line 1 (comment lines aside)
        unit = str(r["unit"]).strip()
        try:
            theta, fc, ft = float(r["theta_deg"]), float(r["Fc"]), float(r["Ft"])
            width = float(r["width_mm"]) if pd.notna(r["width_mm"]) else float("nan")
        except (TypeError, ValueError):
            raise MeasuredError(f"{path}: row {line}: theta_deg, Fc, Ft and width_mm must be numbers") from None
        if not (np.isfinite(theta) and np.isfinite(fc) and np.isfinite(ft)):
            raise MeasuredError(f"{path}: row {line}: theta_deg, Fc, Ft must be finite")
        if unit == "N":
            if not (np.isfinite(width) and width > 0):
                raise MeasuredError(f"{path}: row {line}: unit N needs width_mm > 0 (the width of cut)")
            scale = 1.0 / width
        elif unit in MEASURED_UNITS:
            scale = MEASURED_UNITS[unit]
        else:
            raise MeasuredError(f"{path}: row {line}: unit = {unit!r}: must be one of N, N/mm, N/m")
        out.append({"theta_deg": theta % 180.0, "Fc_N_per_mm": fc * scale, "Ft_N_per_mm": ft * scale})
    if not out:
        raise MeasuredError(f"{path}: no data rows")
    df = pd.DataFrame(out)
    g = df.groupby("theta_deg", sort=True)
    res = g.mean().reset_index()
    res["n_measurements"] = g.size().values
    return res


def measured_at(measured: pd.DataFrame | None, theta: float):
    if measured is None or not len(measured):
        return None
    m = measured[np.isclose(measured["theta_deg"], float(theta) % 180.0)]
    return None if m.empty else m.iloc[0]


def rel_error(ours: float, ref: float) -> float:
    """(ours − ref) / |ref|; NaN when either is missing or ref = 0."""
    if not (np.isfinite(ours) and np.isfinite(ref)) or ref == 0.0:
        return float("nan")
    return float((ours - ref) / abs(ref))


def measured_error_table(forces: pd.DataFrame, measured: pd.DataFrame) -> pd.DataFrame:
    """Per method, dimension and measured θ: our steady means, the measured values and the
    relative errors (ours − measured) / |measured|."""
    prim = primary_cases(forces)
    rows = []
    methods = sorted(set(prim["method"].dropna())) if len(prim) else []
    dims = sorted(set(prim["dimension"].dropna())) if len(prim) else []
    for dim in dims:
        for method in methods:
            for _, m in measured.iterrows():
                p = pick(prim, method, dim, m["theta_deg"])
                row = {"method": method, "dimension": dim, "theta_deg": float(m["theta_deg"]),
                       "alias": None if p is None else p["alias"]}
                for comp in ("Fc", "Ft"):
                    ours = float("nan") if p is None else float(p[f"{comp}_mean_N_per_mm"])
                    meas = float(m[f"{comp}_N_per_mm"])
                    row[f"{comp}_ours_N_per_mm"] = ours
                    row[f"{comp}_measured_N_per_mm"] = meas
                    row[f"{comp}_error_rel"] = rel_error(ours, meas)
                rows.append(row)
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------- speed vs error
def speed_vs_error_table(forces: pd.DataFrame, measured: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per case: run time and problem size against the relative error of Fc and Ft to the
    finest case of its sweep (`reference`; blank for the reference itself and for groups
    without one) and, when given, to the measured value at its θ."""
    rows = []
    by_alias = {a: i for i, a in enumerate(forces["alias"])} if len(forces) else {}
    for _, r in forces.iterrows():
        row = {k: r[k] for k in ("alias", "method", "dimension", "theta_deg", "resolution_um",
                                 "scaled_speed_m_per_s", "run_time_s", "n_nodes", "n_steps")}
        ref = r["reference"] if isinstance(r["reference"], str) else None
        row["reference"] = ref
        is_ref = ref is not None and ref == r["alias"]
        row["is_reference"] = bool(is_ref)
        m = measured_at(measured, r["theta_deg"]) if np.isfinite(r["theta_deg"]) else None
        for comp in ("Fc", "Ft"):
            ours = float(r[f"{comp}_mean_N_per_mm"])
            if ref is not None and not is_ref:
                ref_value = float(forces.iloc[by_alias[ref]][f"{comp}_mean_N_per_mm"])
                row[f"{comp}_error_ref_rel"] = rel_error(ours, ref_value)
            else:
                row[f"{comp}_error_ref_rel"] = float("nan")
            row[f"{comp}_error_measured_rel"] = (rel_error(ours, float(m[f"{comp}_N_per_mm"]))
                                                 if m is not None else float("nan"))
        rows.append(row)
    return pd.DataFrame(rows)


def resolution_order_table(forces: pd.DataFrame) -> pd.DataFrame:
    """Observed order of convergence of Fc and Ft (analysis/convergence.py) from the three
    finest resolutions of every group of cases with the same method, dimension, θ and scaled
    speed and at least three different resolutions. A group where two cases share a
    resolution (a sensitivity study) is left out: which of them to take would be arbitrary."""
    rows = []
    if not len(forces):
        return pd.DataFrame(rows)
    ok = forces[np.isfinite(forces["resolution_um"])]
    for (method, dim, theta, speed), g in ok.groupby(
            ["method", "dimension", "theta_deg", "scaled_speed_m_per_s"], sort=True, dropna=False):
        if g["resolution_um"].nunique() < 3 or g["resolution_um"].duplicated().any():
            continue
        three = g.sort_values("resolution_um", kind="stable").head(3)
        for comp in ("Fc", "Ft"):
            o = observed_order(three["resolution_um"].tolist(), three[f"{comp}_mean_N_per_mm"].tolist(),
                               three[f"{comp}_sem_N_per_mm"].tolist())  # NaN: noise unknown
            rows.append({"method": method, "dimension": dim, "theta_deg": theta,
                         "scaled_speed_m_per_s": speed, "component": comp,
                         "aliases": " ".join(three["alias"]),
                         **{f"h{i}_um": o["h"][i - 1] for i in (1, 2, 3)},
                         **{f"value{i}_N_per_mm": o["f"][i - 1] for i in (1, 2, 3)},
                         "convergence_ratio": o["R"], "order": o["p"],
                         "extrapolated_N_per_mm": o["f_ext"], "gci_fine": o["gci_fine"],
                         "kind": o["kind"]})
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------------ ensembles
def ensemble_table(forces: pd.DataFrame) -> pd.DataFrame:
    """Statistics over microstructures (campaigns/fem-seed-offsets.yaml): one row per group of
    cases whose physics differ only in the layer offset (`microstructure_group`) and that
    holds at least two offsets. Per force, over the cases with a steady mean (their number
    `Fc_n`, `Ft_n`): the mean of their steady means, the
    standard deviation between the cases (n − 1), its standard error std/√n, and the root
    mean square of the cases' own standard errors (the noise within a run, to set beside the
    scatter between microstructures). Empty when no group qualifies."""
    rows = []
    if "microstructure_group" not in forces or not forces["microstructure_group"].notna().any():
        return pd.DataFrame(rows)
    for _, g in forces[forces["microstructure_group"].notna()].groupby("microstructure_group", sort=False):
        if g["layer_offset_um"].nunique() < 2:
            continue
        g = g.sort_values("layer_offset_um", kind="stable")
        first = g.iloc[0]
        n = len(g)
        row = {k: first[k] for k in ("method", "dimension", "theta_deg", "resolution_um",
                                     "scaled_speed_m_per_s")}
        row.update(n_cases=n, layer_offsets_um=" ".join(f"{v:g}" for v in g["layer_offset_um"]),
                   aliases=" ".join(g["alias"]))
        for comp in ("Fc", "Ft"):
            v = g[f"{comp}_mean_N_per_mm"].to_numpy(np.float64)
            ok = np.isfinite(v)                 # a case without a steady mean is left out
            k = int(ok.sum())
            sd = float(np.std(v[ok], ddof=1)) if k >= 2 else math.nan
            row[f"{comp}_n"] = k
            row[f"{comp}_mean_N_per_mm"] = float(np.mean(v[ok])) if k else math.nan
            row[f"{comp}_std_between_N_per_mm"] = sd
            row[f"{comp}_sem_N_per_mm"] = sd / math.sqrt(k) if k >= 2 else math.nan
            sem = g[f"{comp}_sem_N_per_mm"].to_numpy(np.float64)[ok]
            row[f"{comp}_sem_within_rms_N_per_mm"] = float(np.sqrt(np.mean(sem ** 2))) if k else math.nan
        rows.append(row)
    out = pd.DataFrame(rows)
    return out.sort_values(["method", "dimension", "theta_deg", "resolution_um"], kind="stable",
                           ignore_index=True) if len(out) else out


# ----------------------------------------------------------------------------- sensitivity
def sensitivity_table(forces: pd.DataFrame) -> pd.DataFrame:
    """ΔFc, ΔFt of every changed case against the base case (`change` == "") of the same
    method, dimension and θ (issue 7, campaigns/sensitivity-2d.yaml): absolute (N/mm),
    relative to the base, and the combined standard error of the difference. Empty when no
    group has exactly one base and another case."""
    rows = []
    if "change" not in forces or not forces["change"].notna().any():
        return pd.DataFrame(rows)
    for (method, dim, theta), g in forces[forces["change"].notna()].groupby(
            ["method", "dimension", "theta_deg"], sort=True):
        base = g[g["change"] == ""]
        if len(base) != 1:
            continue
        b = base.iloc[0]
        for _, r in g[g["change"] != ""].iterrows():
            row = {"method": method, "dimension": dim, "theta_deg": theta, "change": r["change"],
                   "alias": r["alias"], "base_alias": b["alias"]}
            for comp in ("Fc", "Ft"):
                v, v0 = float(r[f"{comp}_mean_N_per_mm"]), float(b[f"{comp}_mean_N_per_mm"])
                row[f"{comp}_N_per_mm"] = v
                row[f"{comp}_base_N_per_mm"] = v0
                row[f"d{comp}_N_per_mm"] = v - v0
                row[f"d{comp}_rel"] = rel_error(v, v0)
                row[f"d{comp}_sem_N_per_mm"] = math.hypot(float(r[f"{comp}_sem_N_per_mm"]),
                                                          float(b[f"{comp}_sem_N_per_mm"]))
            rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------- files
def write_csv(df: pd.DataFrame, path) -> Path:
    """CSV with NaN/None as empty fields, booleans as true/false, floats to 10 significant digits."""
    path = Path(path)
    out = df.copy()
    for c in out.columns:
        if out[c].dtype == bool:
            out[c] = out[c].map({True: "true", False: "false"})
        elif out[c].dtype == object:
            out[c] = out[c].map(lambda v: ("true" if v else "false") if isinstance(v, (bool, np.bool_)) else v)
    out.to_csv(path, index=False, float_format="%.10g", na_rep="")
    return path


def write_forces_h5(df: pd.DataFrame, path) -> Path:
    """forces.h5: group /forces, one 1-D dataset per column (numbers float64 with a `unit`
    attribute, NaN = missing; text and flags as UTF-8 strings, "" = missing), attrs n_rows
    and columns (the order). Written under a temporary name and renamed."""
    import os

    import h5py

    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial")
    try:
        with h5py.File(tmp, "w") as f:
            g = f.create_group("forces")
            g.attrs["n_rows"] = len(df)
            g.attrs["columns"] = list(df.columns)
            for c in df.columns:
                col = df[c]
                if col.dtype.kind in "fiu":
                    ds = g.create_dataset(c, data=col.to_numpy(dtype=np.float64))
                else:
                    txt = ["" if v is None or (isinstance(v, float) and math.isnan(v))
                           else (("true" if v else "false") if isinstance(v, (bool, np.bool_)) else str(v))
                           for v in col]
                    ds = g.create_dataset(c, data=np.array(txt, dtype=object), dtype=h5py.string_dtype("utf-8"))
                ds.attrs["unit"] = FORCE_COLUMNS.get(c, "") or "1"
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def markdown_table(df: pd.DataFrame, columns: list[str] | None = None, digits: int = 4) -> str:
    """A GitHub markdown table (no extra dependency); NaN/None shown as '—'."""
    cols = [c for c in (columns or list(df.columns)) if c in df.columns]
    if not len(df):
        return "_(none)_\n"

    def fmt(v):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "—"
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (float, np.floating)):
            return f"{v:.{digits}g}"
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(fmt(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"
