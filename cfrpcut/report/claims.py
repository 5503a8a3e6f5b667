"""The paper's testable claims, evaluated on a campaign's forces table (docs/report.md).

Reported, never tuned to: each claim gives our value, the paper's, the rule and one of
HOLDS / FAILS / NOT_EVALUATED. A claim whose inputs are missing (no case at that θ, a value
the result does not hold) is "not evaluated" — never "holds". A claim "at every θ" holds
only if it was evaluated and holds at each of the paper's orientations (0/45/90/135°) and
at every other θ the campaign has; it fails as soon as one evaluated θ fails.

Sources (shared/reference/data.md, "What the paper reports"): thrust SPH above FEM at every
angle; SPH bouncing back at 0° ≈ the edge radius (5 µm); SPH damage depth 0° ~12, 45° ~24,
90° ~24 µm, with FEM damage (failed elements) shallower; FEM longest debond at 135° ~17 µm;
FEM at 90° fibres cut at the contact point, "no bending failure [...] below the cutting plane"
(section 4.1.1, Type IV), and SPH "a fibre failure due to compression at the contact point",
the same mechanism (section 4.2; analysis/fibre_failure.py);
chip morphology, the paper's Figure 29: SPH segmented at 0°, continuous at 45° and 90°; FEM
fragmented at every θ.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cfrpcut.analysis.fibre_failure import BELOW_UM
from cfrpcut.report.tables import measured_at, pick, primary_cases

HOLDS, FAILS, NOT_EVALUATED = "holds", "fails", "not evaluated"

PAPER_THETAS_DEG = (0.0, 45.0, 90.0, 135.0)
#: the brief's tolerance for the SPH bouncing back at 0° against the edge radius
BOUNCING_BACK_TOL_UM = 2.0
#: paper's SPH damage depths (data.md; 45°: the fibre value)
PAPER_SPH_DAMAGE_DEPTH_UM = {0.0: 12.0, 45.0: 24.0, 90.0: 24.0}
#: relative tolerance for "against ~12/24/24 µm": the paper reads depths off contour plots
#: ("~"), to about a fibre diameter (7.5 µm) in 24 µm; fixed here before any result was seen
DAMAGE_DEPTH_REL_TOL = 0.25
#: FEM at 135°: "a maximum debonding length of ~17 µm" (section 4.1.1; analysis/debond.py), read
#: off the same kind of contour plot as the damage depths, so the same ±25 %
PAPER_FEM_DEBOND_135_UM = 17.0
#: at 90°: the share of fibre layers that fail first below the cutting plane; the paper's FEM
#: observed none ("No bending failure [...] was observed", section 4.1.1), its SPH a failure
#: "due to compression at the contact point", "similar to [...] the FEM model" (section 4.2)
PAPER_BENDING_SHARE_90 = 0.0
#: Figure 29
PAPER_SPH_MORPHOLOGY = {0.0: ("segmented",), 45.0: ("continuous",), 90.0: ("continuous",)}
FRAGMENTED = ("segmented", "powder-like")  # "fragmented" in our classes: not one continuous chip
#: with measured forces: the paper finds SPH Fc closer to experiment than FEM at 0° and 90°
PAPER_SPH_CLOSER_FC_DEG = (0.0, 90.0)

COLUMNS = ["claim", "dimension", "theta_deg", "statement", "our_value", "paper_value", "unit",
           "rule", "status", "detail"]


def _num(row, col) -> float:
    if row is None:
        return float("nan")
    v = row.get(col) if hasattr(row, "get") else None
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _text(row, col):
    if row is None:
        return None
    v = row.get(col)
    if v is None or (isinstance(v, float) and math.isnan(v)) or v == "":
        return None
    return str(v)


def _fmt(v: float, unit: str = "") -> str:
    return "missing" if not np.isfinite(v) else f"{v:.4g}{(' ' + unit) if unit else ''}"


def _overall(claim: str, dim, statement: str, rows: list[dict], rule: str) -> dict:
    st = [r["status"] for r in rows]
    n_eval = sum(s != NOT_EVALUATED for s in st)
    if FAILS in st:
        status = FAILS
    elif rows and all(s == HOLDS for s in st):
        status = HOLDS
    else:
        status = NOT_EVALUATED
    failing = [f"{r['theta_deg']:g}°" for r in rows if r["status"] == FAILS]
    missing = [f"{r['theta_deg']:g}°" for r in rows if r["status"] == NOT_EVALUATED]
    detail = f"{n_eval} of {len(rows)} θ evaluated"
    if failing:
        detail += f"; fails at {', '.join(failing)}"
    if missing:
        detail += f"; not evaluated at {', '.join(missing)}"
    return {"claim": claim, "dimension": dim, "theta_deg": float("nan"), "statement": statement + " (every θ)",
            "our_value": float(n_eval), "paper_value": float(len(rows)), "unit": "θ evaluated",
            "rule": rule, "status": status, "detail": detail}


def _thetas(forces: pd.DataFrame, dim) -> list[float]:
    have = {float(t) for t in forces.loc[forces["dimension"] == dim, "theta_deg"] if np.isfinite(t)}
    return sorted(have | set(PAPER_THETAS_DEG))


def evaluate_claims(forces: pd.DataFrame, measured: pd.DataFrame | None = None) -> pd.DataFrame:
    """All claims for every dimension present in the forces table (tables.forces_frame)."""
    out: list[dict] = []
    if not len(forces):
        return pd.DataFrame(columns=COLUMNS)
    prim = primary_cases(forces)
    for dim in sorted(set(forces["dimension"].dropna())):
        thetas = _thetas(forces, dim)

        # --- C1: SPH Ft > FEM Ft at every θ
        rows = []
        for th in thetas:
            s, f = pick(prim, "sph", dim, th), pick(prim, "fem", dim, th)
            vs, vf = _num(s, "Ft_mean_N_per_mm"), _num(f, "Ft_mean_N_per_mm")
            d = vs - vf
            se = math.hypot(_num(s, "Ft_sem_N_per_mm"), _num(f, "Ft_sem_N_per_mm"))
            status = NOT_EVALUATED if not np.isfinite(d) else (HOLDS if d > 0 else FAILS)
            detail = f"SPH Ft {_fmt(vs, 'N/mm')}, FEM Ft {_fmt(vf, 'N/mm')}"
            if np.isfinite(d) and np.isfinite(se) and se > 0:
                detail += f"; difference {d / se:.2g} combined standard errors"
            rows.append({"claim": "sph_thrust_above_fem", "dimension": dim, "theta_deg": th,
                         "statement": "SPH thrust force above FEM thrust force", "our_value": d,
                         "paper_value": float("nan"), "unit": "N/mm (SPH − FEM)",
                         "rule": "Ft_SPH − Ft_FEM > 0", "status": status, "detail": detail})
        out += rows
        out.append(_overall("sph_thrust_above_fem", dim, "SPH thrust force above FEM thrust force",
                            rows, "Ft_SPH − Ft_FEM > 0 at every θ"))

        # --- C2: SPH bouncing back at 0° within 2 µm of the edge radius
        s = pick(prim, "sph", dim, 0.0)
        bb, r = _num(s, "bouncing_back_um"), _num(s, "edge_radius_um")
        d = bb - r
        status = NOT_EVALUATED if not np.isfinite(d) else (HOLDS if abs(d) <= BOUNCING_BACK_TOL_UM else FAILS)
        detail = f"bouncing back {_fmt(bb, 'µm')}, edge radius {_fmt(r, 'µm')}"
        bm, bs = _num(s, "bouncing_back_mean_um"), _num(s, "bouncing_back_std_um")
        if np.isfinite(bm) and np.isfinite(bs):
            detail += f" (over the measured frames {_fmt(bm, 'µm')} ± {_fmt(bs, 'µm')})"
        rec = None if s is None else s.get("recovery_converged")
        if isinstance(rec, (bool, np.bool_)) and not rec:
            detail += "; recovery not converged within the cut"
        out.append({"claim": "sph_bouncing_back_0deg", "dimension": dim, "theta_deg": 0.0,
                    "statement": "SPH bouncing back at 0° close to the edge radius", "our_value": bb,
                    "paper_value": r, "unit": "µm",
                    "rule": f"|bb − r_edge| ≤ {BOUNCING_BACK_TOL_UM:g} µm", "status": status, "detail": detail})

        # --- C3: SPH damage depth > FEM failed-element depth at every θ (not the FEM damage
        # depth, which counts damaged interfaces too: docs/analysis.md "Damage depth")
        rows = []
        for th in thetas:
            s, f = pick(prim, "sph", dim, th), pick(prim, "fem", dim, th)
            vs, vf = _num(s, "damage_depth_um"), _num(f, "failed_element_depth_um")
            d = vs - vf
            status = NOT_EVALUATED if not np.isfinite(d) else (HOLDS if d > 0 else FAILS)
            rows.append({"claim": "sph_damage_deeper_than_fem", "dimension": dim, "theta_deg": th,
                         "statement": "SPH damage depth greater than FEM failed-element depth",
                         "our_value": d, "paper_value": float("nan"), "unit": "µm (SPH − FEM)",
                         "rule": "depth_SPH − depth_FEM > 0", "status": status,
                         "detail": f"SPH {_fmt(vs, 'µm')}, FEM {_fmt(vf, 'µm')}"})
        out += rows
        out.append(_overall("sph_damage_deeper_than_fem", dim,
                            "SPH damage depth greater than FEM failed-element depth", rows,
                            "depth_SPH − depth_FEM > 0 at every θ"))

        # --- C4: SPH damage depth against the paper's values
        for th, ref in PAPER_SPH_DAMAGE_DEPTH_UM.items():
            s = pick(prim, "sph", dim, th)
            v = _num(s, "damage_depth_um")
            status = NOT_EVALUATED if not np.isfinite(v) else (
                HOLDS if abs(v - ref) <= DAMAGE_DEPTH_REL_TOL * ref else FAILS)
            out.append({"claim": "sph_damage_depth_paper", "dimension": dim, "theta_deg": th,
                        "statement": f"SPH damage depth ~{ref:g} µm", "our_value": v, "paper_value": ref,
                        "unit": "µm", "rule": f"within ±{100 * DAMAGE_DEPTH_REL_TOL:g} % of the paper",
                        "status": status, "detail": f"SPH damage depth {_fmt(v, 'µm')}"})

        # --- C4b: FEM longest debond at 135° against the paper's
        f = pick(prim, "fem", dim, 135.0)
        v, ref = _num(f, "debond_longest_um"), PAPER_FEM_DEBOND_135_UM
        status = NOT_EVALUATED if not np.isfinite(v) else (
            HOLDS if abs(v - ref) <= DAMAGE_DEPTH_REL_TOL * ref else FAILS)
        out.append({"claim": "fem_debond_length_135deg", "dimension": dim, "theta_deg": 135.0,
                    "statement": f"FEM longest debond ~{ref:g} µm at 135°", "our_value": v, "paper_value": ref,
                    "unit": "µm", "rule": f"within ±{100 * DAMAGE_DEPTH_REL_TOL:g} % of the paper", "status": status,
                    "detail": f"longest debond {_fmt(v, 'µm')}, down to {_fmt(_num(f, 'debond_depth_um'), 'µm')} "
                              "below the cutting plane"})

        # --- C4c: at 90° both methods cut the fibre at the contact, none bent to failure below the plane
        for method, name in (("fem", "FEM"), ("sph", "SPH")):
            f = pick(prim, method, dim, 90.0)
            v, n = _num(f, "fibre_bending_share"), _num(f, "fibre_layers_failed")
            status = NOT_EVALUATED if not np.isfinite(v) else (HOLDS if v <= PAPER_BENDING_SHARE_90 else FAILS)
            out.append({"claim": f"{method}_fibre_cut_at_contact_90deg", "dimension": dim, "theta_deg": 90.0,
                        "statement": f"{name} fibres cut at the contact point, no bending failure below the "
                                     "cutting plane at 90°",
                        "our_value": v, "paper_value": PAPER_BENDING_SHARE_90, "unit": "share of fibre layers",
                        "rule": "no layer fails first below the cutting plane", "status": status,
                        "detail": f"missing ({name} frames at 90°)" if not np.isfinite(v) else
                                  f"{round(v * n)} of {round(n)} fibre layers failed first more than "
                                  f"{BELOW_UM:g} µm below the cutting plane"})

        # --- C5: chip morphology against Figure 29
        for th, want in PAPER_SPH_MORPHOLOGY.items():
            out.append(_morph_row(pick(prim, "sph", dim, th), "sph", dim, th, want))
        rows = [_morph_row(pick(prim, "fem", dim, th), "fem", dim, th, FRAGMENTED) for th in thetas]
        out += rows
        out.append(_overall("chip_morphology_fig29_fem", dim, "FEM chip fragmented (Figure 29)", rows,
                            "segmented or powder-like at every θ"))

        # --- with measured forces: C6 SPH Fc closer than FEM at 0° and 90°; C7 thrust under experiment
        for th in PAPER_SPH_CLOSER_FC_DEG:
            m = measured_at(measured, th)
            s, f = pick(prim, "sph", dim, th), pick(prim, "fem", dim, th)
            meas = _num(m, "Fc_N_per_mm")
            es, ef = abs(_num(s, "Fc_mean_N_per_mm") - meas), abs(_num(f, "Fc_mean_N_per_mm") - meas)
            d = ef - es
            status = NOT_EVALUATED if not np.isfinite(d) else (HOLDS if d > 0 else FAILS)
            out.append({"claim": "sph_fc_closer_to_measured", "dimension": dim, "theta_deg": th,
                        "statement": "SPH cutting force closer to the measured one than FEM", "our_value": d,
                        "paper_value": float("nan"), "unit": "N/mm (|FEM − meas| − |SPH − meas|)",
                        "rule": "|Fc_FEM − Fc_meas| − |Fc_SPH − Fc_meas| > 0", "status": status,
                        "detail": "no measured value (--measured)" if m is None else
                        f"|SPH − meas| {_fmt(es, 'N/mm')}, |FEM − meas| {_fmt(ef, 'N/mm')}"})
        for method in ("sph", "fem"):
            rows = []
            for th in thetas:
                m = measured_at(measured, th)
                p = pick(prim, method, dim, th)
                v, meas = _num(p, "Ft_mean_N_per_mm"), _num(m, "Ft_N_per_mm")
                d = v - meas
                status = NOT_EVALUATED if not np.isfinite(d) else (HOLDS if d < 0 else FAILS)
                rows.append({"claim": f"{method}_thrust_below_measured", "dimension": dim, "theta_deg": th,
                             "statement": f"{method.upper()} thrust force below the measured one",
                             "our_value": d, "paper_value": float("nan"), "unit": "N/mm (ours − measured)",
                             "rule": "Ft − Ft_meas < 0", "status": status,
                             "detail": f"ours {_fmt(v, 'N/mm')}, measured {_fmt(meas, 'N/mm')}"})
            out += rows
            out.append(_overall(f"{method}_thrust_below_measured", dim,
                                f"{method.upper()} thrust force below the measured one", rows,
                                "Ft − Ft_meas < 0 at every θ"))
    return pd.DataFrame(out, columns=COLUMNS)


def _morph_row(p, method: str, dim, th: float, want: tuple[str, ...]) -> dict:
    got = _text(p, "chip_morphology")
    status = NOT_EVALUATED if got is None else (HOLDS if got in want else FAILS)
    return {"claim": f"chip_morphology_fig29_{method}", "dimension": dim, "theta_deg": th,
            "statement": f"{method.upper()} chip {' or '.join(want)} (Figure 29)",
            "our_value": _num(p, "chip_largest_fraction"), "paper_value": float("nan"),
            "unit": "largest fragment / chip mass", "rule": f"class in {{{', '.join(want)}}}",
            "status": status, "detail": f"class {got or 'missing'}"}
