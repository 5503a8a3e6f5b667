"""FEM 90° push test: the first fibre layer pushed by the tool with every fibre unbreakable.

docs/fem.md "The two failure sites under a push" gives the figures and what they show. The
fibres get Xt = Xc = 100 GPa, so the tool pushes the first layer (centre line x_c = 6.25 µm at
layer offset −6.25 µm) without cutting it; the shipped fibre criterion f = max(σ1/Xt, −σ3/Xc)
with Table 1's Xt and Xc is then read after every block in two zones of that layer, as in
"The two failure sites, block by block": the contact zone (initial centroid at most 2.5 µm
below the cutting plane, `analysis.fibre_failure.BELOW_UM`), the root zone (from there down
to 2 × the depth of cut, 30 µm, where the cut's layers break at their root) and the clamp
(deeper, down to the micro zone's tie to the EHM, where a pushed layer's bending moment is
largest).

  --variant shipped   the shipped matrix and interface (they yield, fail and debond)
  --variant elastic   matrix yield 5 GPa, interface strengths 10 GPa (Gc 100 N/mm, so that
                      the cohesive law stays valid): a linear elastic contact problem

Run (one thread; about 1 / 4 / 25 minutes per variant at 1 / 0.75 / 0.5 µm):

    NUMBA_NUM_THREADS=1 python studies/fem_90deg_push.py run --seed 1 --variant elastic
    python studies/fem_90deg_push.py table push-*.npz
"""
from __future__ import annotations

import argparse
import tempfile

import numpy as np

from cfrpcut.analysis.fibre_failure import BELOW_UM
from cfrpcut.config.loading import load_case
from cfrpcut.engine import layout as L
from cfrpcut.fem.nonlocal_fibre import averaged_index, averaging_weights
from cfrpcut.materials.data import FIBRE
from cfrpcut.materials.fibre import fibre_failure_index
from cfrpcut.materials.props import ORTHO_NPROPS, ORTHO_XC, ORTHO_XT
from cfrpcut.runner import run_case

CONFIG = "configs/fem-2d-90deg.yaml"
OFFSET_UM = -6.25              # fibre centre lines at x = 12.5 k + 6.25 µm: the first one whole
XC_UM = 6.25
HALF_WIDTH_UM = 3.75           # D / 2
# Table 1's strengths: the criterion read, not the one the run uses (its fibres are unbreakable)
XT_PA, XC_PA = FIBRE["Xt_GPa"] * 1e9, FIBRE["Xc_GPa"] * 1e9
PF = np.zeros(ORTHO_NPROPS)
PF[ORTHO_XT], PF[ORTHO_XC] = XT_PA, XC_PA
TOOL_X_UM = (-4, -3, -2, -1, 0, 1, 2, 3, 4, 5)
ZONES = ("contact", "root", "clamp")
# the overrides of the variants (also the SPH-against-FEM ladder's, studies/sph_fem_ladder.py)
SHORT = {"cut.length_um": 10.0, "workpiece.ahead_um": 30.0}
UNBREAKABLE_FIBRE = {"materials.fibre.Xt_GPa": 100.0, "materials.fibre.Xc_GPa": 100.0}
ELASTIC_MATRIX = {"materials.matrix.yield_MPa": 5000.0,
                  "materials.matrix.hardening": [[0.0, 5000.0], [0.32, 6000.0]]}
# strengths 10 GPa, Gc 100 N/mm so that the cohesive law stays valid: interfaces that hold
STRONG_INTERFACE = {"materials.interface.normal_strength_MPa": 10000.0,
                    "materials.interface.shear_strength_MPa": 10000.0,
                    "materials.interface.Gc_N_per_mm": 100.0}
COLUMNS = ("tool_x_um", "Fc_N_per_mm", "n_alive") + sum(
    ((f"f_{z}", f"h_{z}_um") for z in ZONES), ())


def overrides(seed_um: float, variant: str, short: bool = False) -> dict:
    """The case's overrides; short: 10 µm of cut and 30 µm ahead (a 40 µm workpiece, a third of
    the elements, for the finest seeds; the pushed layer is 34 µm from the far end)."""
    ov = {"method.seed_um": seed_um, "output.n_frames": 2, "workpiece.layer_offset_um": OFFSET_UM,
          **UNBREAKABLE_FIBRE, "name": f"push-{seed_um:g}-{variant}"}
    if short:
        ov.update({**SHORT, "name": f"push-{seed_um:g}-{variant}-short"})
    if variant == "elastic":
        ov.update({**ELASTIC_MATRIX, **STRONG_INTERFACE})
    return ov


def fibre_index(stress: np.ndarray) -> np.ndarray:
    """f = max(σ1/Xt, −σ3/Xc) of Voigt stresses (m, 6), the FEM's fibre criterion
    (`materials.fibre.fibre_failure_index`, as fem/step.py reads it)."""
    return np.array([fibre_failure_index(tuple(row), PF)
                     for row in np.asarray(stress, np.float64)])


class _Stop(Exception):
    pass


def run(seed_um: float, variant: str, x_stop_um: float, short: bool = False) -> dict:
    """Zone rows per block, and the layer's stresses per block (for `nonlocal_index`)."""
    case = load_case(CONFIG, overrides(seed_um, variant, short))
    rows, fields, ctx = [], [], {}

    def block(_frac, st):
        d = st.method
        if "idx" not in ctx:
            c0 = st.x[:, :2][d["quads"]].mean(axis=1) * 1e6
            ctx["idx"] = idx = np.nonzero((d["phase"] == 1)
                                          & (np.abs(c0[:, 0] - XC_UM) < HALF_WIDTH_UM))[0]
            ctx["h"] = c0[idx, 1] + case.cut.depth_um      # height above the cutting plane
            ctx["c0"] = c0[idx]
            ctx["area"] = d["area0"][idx] * 1e12           # reference areas, µm²
        idx, h = ctx["idx"], ctx["h"]
        fields.append(np.where(d["alive"][idx, None], d["stress"][idx], np.nan))
        f = fibre_index(d["stress"][idx])
        hist = st.history[-1]
        fc = float(hist[-1, L.HCOL["Fc_N"]]) * 1e-3 if len(hist) else np.nan
        row = [float(st.sc[L.S_TOOL_X]) * 1e6, fc, float(d["alive"].sum())]
        for zone in zone_masks(h, case.cut.depth_um):
            j = int(np.argmax(np.where(zone, f, -np.inf)))
            row += [f[j], h[j]]
        rows.append(row)
        if row[0] > x_stop_um:
            raise _Stop

    with tempfile.TemporaryDirectory() as out:
        try:
            run_case(case, out, progress=block)
        except _Stop:
            pass
    return {"rows": np.array(rows), "stress": np.array(fields), "c0_um": ctx["c0"],
            "area_um2": ctx["area"], "h_um": ctx["h"]}


def nonlocal_index(stress: np.ndarray, c0_um: np.ndarray, area_um2: np.ndarray,
                   radius_um: float) -> np.ndarray:
    """Per block (stress (blocks, m, 6), NaN rows deleted), the layer's f of the stress
    averaged within radius_um, as `damage.fem.fibre_failure_radius_um` reads it
    (`fem.nonlocal_fibre`, with Table 1's Xt and Xc)."""
    m = c0_um.shape[0]
    ptr, idx, w = averaging_weights(c0_um * 1e-6, area_um2 * 1e-12, np.arange(m),
                                    radius_um * 1e-6)
    out = np.full(stress.shape[:2], np.nan)
    for b, s in enumerate(stress):
        alive = np.isfinite(s[:, 0]).astype(np.float64)
        s = np.nan_to_num(s)
        for r in np.nonzero(alive)[0]:
            out[b, r] = averaged_index(r, ptr, idx, w, s, alive, PF)
    return out


def zone_masks(h_um: np.ndarray, depth_um: float = 15.0):
    """The contact, root and clamp zones of the layer by initial height above the plane."""
    root_end = -2.0 * depth_um
    return (h_um >= -BELOW_UM, (h_um < -BELOW_UM) & (h_um >= root_end), h_um < root_end)


def table(paths: list[str], radii_um: list[float]) -> None:
    print("tool x (µm):      " + " ".join(f"{x:5.0f}" for x in TOOL_X_UM))
    for p in paths:
        d = np.load(p)
        r, label = d["rows"], str(d["label"])
        tx = r[:, 0]
        at = {c: np.interp(TOOL_X_UM, tx, r[:, k]) for k, c in enumerate(COLUMNS)}
        print(label)
        for c in ("Fc_N_per_mm",) + tuple(f"f_{z}" for z in ZONES):
            print(f"  {c:<15} " + " ".join(f"{x:5.2f}" for x in at[c]))
        masks = zone_masks(d["h_um"]) if radii_um else ()
        for rad in radii_um:
            fnl = nonlocal_index(d["stress"], d["c0_um"], d["area_um2"], rad)
            for z, m in zip(ZONES[:2], masks):
                col = np.nanmax(np.where(m[None, :], fnl, np.nan), axis=1)
                print(f"  f_{z} R={rad:g}".ljust(17) + " "
                      + " ".join(f"{x:5.2f}" for x in np.interp(TOOL_X_UM, tx, col)))
        reach = []
        for z in ZONES:
            hit = r[:, COLUMNS.index(f"f_{z}")] >= 1.0
            reach.append(f"{z} {tx[np.argmax(hit)]:.2f}" if hit.any() else f"{z} -")
        print(f"  f = 1 at tool x (µm): {', '.join(reach)}; {len(tx)} blocks; "
              f"{r[-1, 2]:.0f} of {r[0, 2]:.0f} elements alive at the end")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("run")
    a.add_argument("--seed", type=float, required=True, help="FEM seed, µm")
    a.add_argument("--variant", choices=("shipped", "elastic"), required=True)
    a.add_argument("--x-stop", type=float, default=6.0, help="tool x to stop at, µm")
    a.add_argument("--short", action="store_true", help="a 40 µm workpiece (`overrides`)")
    a.add_argument("--out", help="result .npz (default push-SEED-VARIANT.npz)")
    t = sub.add_parser("table")
    t.add_argument("paths", nargs="+")
    t.add_argument("--radius", type=float, action="append", default=[],
                   help="also read the criterion averaged over this radius, µm (repeatable)")
    args = ap.parse_args()
    if args.cmd == "run":
        res = run(args.seed, args.variant, args.x_stop, args.short)
        out = args.out or f"push-{args.seed:g}-{args.variant}.npz"
        label = f"seed {args.seed:g} µm, {args.variant}{', short' if args.short else ''}"
        np.savez(out, label=label, **res)
        print(f"{len(res['rows'])} blocks -> {out}")
    else:
        table(args.paths, args.radius)


if __name__ == "__main__":
    main()
