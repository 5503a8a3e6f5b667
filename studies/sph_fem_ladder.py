"""SPH against FEM, one ingredient at a time, on the scene of the 90° configs.

docs/sph.md "SPH against FEM, ingredient by ingredient" gives the figures and what they show.
Each rung is the same case for both methods (`configs/{sph,fem}-2d-90deg.yaml`, which differ
in `method` only) with overrides that switch ingredients off, so that a difference between
the methods' forces at one rung and not at the one before belongs to the ingredient added:

  elastic-matrix   no fibre in the micro zone, the matrix elastic: the tool pushed 10 µm into
                   an elastic block (contact, elasticity, boundaries)
  elastic-90       the 90° layers, fibres unbreakable, matrix elastic, interfaces that hold
                   (the push study's elastic variant, studies/fem_90deg_push.py)
  matrix-cut       no fibre in the micro zone, the shipped matrix: a 40 µm cut of epoxy
                   (J2 plasticity and the methods' own failure: SPH degrades by D, FEM deletes)
  unbreakable-90   the 90° layers, fibres unbreakable, the shipped matrix, interfaces that
                   hold: the tool pushed 10 µm (the fibre layer's support by the failed matrix)

The full cut (every ingredient) is the paper-2d campaign (docs/report.md).

Run (one thread; 1 µm: 5-80 s a push, 10-210 s the cut; 0.5 µm: 20-620 s a push, 90-3300 s
the cut):

    NUMBA_NUM_THREADS=1 python studies/sph_fem_ladder.py run elastic-matrix sph 1
    python studies/sph_fem_ladder.py table ladder-*.npz
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import tempfile
from pathlib import Path

import numpy as np

from cfrpcut.config.loading import load_case
from cfrpcut.results.hdf5 import read_result
from cfrpcut.runner import run_case

_spec = importlib.util.spec_from_file_location(
    "fem_90deg_push", Path(__file__).resolve().with_name("fem_90deg_push.py"))
push = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(push)             # the push study's variants, not a copy of them

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {m: ROOT / "configs" / f"{m}-2d-90deg.yaml" for m in ("sph", "fem")}
RESOLUTION = {"sph": "method.spacing_um", "fem": "method.seed_um"}
# 2D layers at Vf = 0.01 lie 750 µm apart; shifted by 100 µm none falls in the 50 µm workpiece
NO_FIBRE = {"workpiece.fibre_volume_fraction": 0.01, "workpiece.layer_offset_um": 100.0}
UNBREAKABLE_FIBRE = {**push.UNBREAKABLE_FIBRE,
                     "workpiece.layer_offset_um": push.OFFSET_UM}   # the first layer whole at x = 2.5-10 µm
PUSH = push.SHORT                # a 10 µm push on a 40 µm workpiece
CUT = {"cut.length_um": 40.0, "workpiece.ahead_um": 30.0}
RUNGS = {
    "elastic-matrix": {**PUSH, **NO_FIBRE, **push.ELASTIC_MATRIX},
    "elastic-90": {**PUSH, **UNBREAKABLE_FIBRE, **push.ELASTIC_MATRIX, **push.STRONG_INTERFACE},
    "matrix-cut": {**CUT, **NO_FIBRE},
    "unbreakable-90": {**PUSH, **UNBREAKABLE_FIBRE, **push.STRONG_INTERFACE},
}
PUSH_AT_UM = (3.0, 5.0, 7.0)     # tool travel at which a push is read (contact from ~1 µm)
PUSH_MEAN_UM = (1.0, 8.0)        # and averaged over this travel (the tool's work per travel)
CUT_FROM_UM = 4.0                # a cut is averaged from here on (past the edge's entry)


def overrides(rung: str, method: str, resolution_um: float, extra: dict | None = None) -> dict:
    ov = {**RUNGS[rung], RESOLUTION[method]: resolution_um, "output.n_frames": 2,
          "runtime.progress": False,
          "name": f"ladder-{rung}-{method}-{resolution_um:g}"}
    ov.update(extra or {})
    return ov


def run(rung: str, method: str, resolution_um: float, extra: dict | None = None) -> dict:
    case = load_case(CONFIGS[method], overrides(rung, method, resolution_um, extra))
    with tempfile.TemporaryDirectory() as out:
        r = read_result(run_case(case, out))
        h = {k: np.asarray(r.history[k]) for k in r.history}
    return {"travel_um": h["tool_displacement_m"] * 1e6, "Fc": h["Fc_N_per_mm"],
            "Ft": h["Ft_N_per_mm"],
            **{k: h[k] for k in ("internal_J_per_m", "plastic_J_per_m", "hourglass_J_per_m",
                                 "viscous_J_per_m", "external_tool_J_per_m") if k in h}}


def reading(d) -> dict:
    """A push: Fc and Ft (N/mm) at the travels PUSH_AT_UM, each the mean over ±0.5 µm, and
    their means over PUSH_MEAN_UM ("mean"; robust where layers fail one by one); a cut:
    the means over travel ≥ CUT_FROM_UM and their standard errors over the complete 4 µm
    blocks."""
    x, out = d["travel_um"], {}
    if str(d["rung"]).endswith("cut"):
        m = x >= CUT_FROM_UM
        blocks = np.floor((x[m] - CUT_FROM_UM) / 4.0)
        full = np.arange(int((x[-1] - CUT_FROM_UM) // 4.0))      # complete blocks only
        for f in ("Fc", "Ft"):
            means = np.array([d[f][m][blocks == b].mean() for b in full])
            out[f] = (float(d[f][m].mean()), float(means.std(ddof=1) / np.sqrt(means.size)))
        return out
    for at in PUSH_AT_UM:
        m = np.abs(x - at) <= 0.5
        out[at] = (float(d["Fc"][m].mean()), float(d["Ft"][m].mean()))
    m = (x >= PUSH_MEAN_UM[0]) & (x <= PUSH_MEAN_UM[1])
    out["mean"] = (float(d["Fc"][m].mean()), float(d["Ft"][m].mean()))
    return out


def table(paths: list[str]) -> None:
    for p in paths:
        d = np.load(p)
        r = reading(d)
        label = f"{d['rung']} {d['method']} {float(d['resolution_um']):g} µm {d['extra']}"
        # the control's (SPH) or hourglass (FEM) energy over the internal energy at the end
        # of a cut, at the last reading of a push
        k = -1 if "Fc" in r else int(np.searchsorted(d["travel_um"], PUSH_AT_UM[-1]))
        ip = d["internal_J_per_m"][k]
        shares = f"hourglass/IE {d['hourglass_J_per_m'][k] / ip:.3f}" if ip > 0 else ""
        if "Fc" in r:
            print(f"{label}: Fc {r['Fc'][0]:.3f} ± {r['Fc'][1]:.3f}, Ft {r['Ft'][0]:.3f} ± "
                  f"{r['Ft'][1]:.3f} N/mm; plastic {d['plastic_J_per_m'][-1]:.4f} J/m; {shares}")
        else:
            print(f"{label}: " + "; ".join((f"at {at:g} µm" if at != "mean" else "mean")
                                           + f" Fc {fc:.3f} Ft {ft:.3f}"
                                           for at, (fc, ft) in r.items()) + f"; {shares}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("run")
    a.add_argument("rung", choices=tuple(RUNGS))
    a.add_argument("method", choices=tuple(CONFIGS))
    a.add_argument("resolution", type=float, help="spacing (SPH) or seed (FEM), µm")
    a.add_argument("--set", default="{}", help='further overrides as JSON, e.g. '
                   '\'{"method.tensile_control": false}\'')
    a.add_argument("--out", help="result .npz (default ladder-RUNG-METHOD-RES.npz)")
    t = sub.add_parser("table")
    t.add_argument("paths", nargs="+")
    args = ap.parse_args()
    if args.cmd == "run":
        extra = json.loads(args.set)
        res = run(args.rung, args.method, args.resolution, extra)
        out = args.out or f"ladder-{args.rung}-{args.method}-{args.resolution:g}.npz"
        np.savez(out, rung=args.rung, method=args.method, resolution_um=args.resolution,
                 extra=json.dumps(extra), **res)
        print(f"{res['travel_um'].size} samples -> {out}")
    else:
        table(args.paths)


if __name__ == "__main__":
    main()
