"""Report plots (matplotlib, Agg backend; PNG): forces against θ, histories, speed against
error, field snapshots. Each function writes one file and returns its path (None when
there is nothing to plot)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

COLOURS = {"sph": "#1f77b4", "fem": "#d62728", "measured": "#555555"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._") or "case"


def forces_vs_theta(path, forces: pd.DataFrame, measured: pd.DataFrame | None = None):
    """Grouped bars of Fc and Ft against θ: SPH, FEM (the primary case per θ, error bars =
    standard error) and measured (as the paper's Figures 32–33)."""
    from cfrpcut.report.tables import measured_at, pick, primary_cases

    prim = primary_cases(forces) if len(forces) else forces
    thetas = sorted({float(t) for t in prim.get("theta_deg", []) if np.isfinite(t)}
                    | (set(measured["theta_deg"]) if measured is not None else set()))
    if not thetas:
        return None
    dims = sorted(set(prim["dimension"].dropna())) if len(prim) else [2]
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    groups = [(m, d) for d in dims for m in ("sph", "fem")
              if len(prim) and ((prim["method"] == m) & (prim["dimension"] == d)).any()]
    series = [(f"{m.upper()} {d}D", m, d) for m, d in groups] + ([("measured", "measured", None)]
                                                                 if measured is not None else [])
    w = 0.8 / max(len(series), 1)
    x = np.arange(len(thetas))
    for ax, comp, title in ((axes[0], "Fc", "cutting force Fc"), (axes[1], "Ft", "thrust force Ft")):
        all_vals: list[float] = []
        for k, (label, m, d) in enumerate(series):
            vals, errs = [], []
            for th in thetas:
                if m == "measured":
                    r = measured_at(measured, th)
                    vals.append(np.nan if r is None else r[f"{comp}_N_per_mm"])
                    errs.append(0.0)
                else:
                    r = pick(prim, m, d, th)
                    vals.append(np.nan if r is None else r[f"{comp}_mean_N_per_mm"])
                    e = np.nan if r is None else r[f"{comp}_sem_N_per_mm"]
                    errs.append(0.0 if not np.isfinite(e) else e)
            all_vals += [float(v) for v in vals]
            xs = x + (k - (len(series) - 1) / 2) * w
            ax.bar(xs, vals, w, yerr=errs, capsize=3,
                   label=label, color=COLOURS.get(m), alpha=1.0 if d in (None, dims[0]) else 0.6)
            for xi, v in zip(xs, vals):
                if not np.isfinite(v):  # a missing value is shown as missing, not as zero
                    ax.text(xi, 0, "n/a", ha="center", va="bottom", fontsize=7,
                            color=COLOURS.get(m))
        ax.set_xlim(-0.5, len(thetas) - 0.5)
        if not any(np.isfinite(v) for v in all_vals):
            ax.set_ylim(0.0, 1.0)
            ax.text(0.5, 0.5, "no steady forces in these results", ha="center", va="center",
                    transform=ax.transAxes, fontsize=9)
        ax.set_xticks(x, [f"{t:g}°" for t in thetas])
        ax.set_xlabel("fibre orientation θ")
        ax.set_ylabel(f"{comp} (N/mm)")
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def force_history(path, ex: dict):
    """Fc and Ft against tool travel for one case, the steady window shaded."""
    x, series = ex.get("x_um"), ex.get("series") or {}
    if x is None or not series:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6), constrained_layout=True)
    for comp, ls in (("Fc", "-"), ("Ft", "--")):
        if comp in series:
            ax.plot(x, series[comp], ls, lw=1.0, label=comp)
    win = ex.get("window")
    if win is not None:
        ax.axvspan(win[0], win[1], color="0.85", zorder=0, label="steady window")
    blocks = ex.get("Fc_blocks")
    if blocks is not None and blocks.n_blocks > 0:  # what DESIGN.md's test compares, block by block
        edges = blocks.window_start_um + blocks.period_um * np.arange(blocks.n_blocks + 1)
        ax.stairs(blocks.block_means, edges, baseline=None, color="k", lw=1.4,
                  label="Fc p-block means")
    ax.set_xlabel("tool travel (µm)")
    ax.set_ylabel("force (N/mm)")
    ax.set_title(f"{ex['alias']}: {str(ex.get('method') or '').upper()} θ = {ex.get('theta_deg', np.nan):g}°")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def speed_vs_error(path, speed: pd.DataFrame):
    """Run time against |relative error| of Fc (to the sweep's finest case, or measured)."""
    if not len(speed):
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    n = 0
    for col, marker, what in (("Fc_error_ref_rel", "o", "vs finest case"),
                              ("Fc_error_measured_rel", "s", "vs measured")):
        for m in ("sph", "fem"):
            sel = (speed["method"] == m) & np.isfinite(speed[col].astype(float)) \
                & np.isfinite(speed["run_time_s"].astype(float))
            if sel.any():
                ax.scatter(speed.loc[sel, "run_time_s"], 100 * np.abs(speed.loc[sel, col].astype(float)),
                           marker=marker, color=COLOURS[m], label=f"{m.upper()} {what}")
                if col == "Fc_error_ref_rel":  # one sweep per θ, joined in order of cost
                    for _, g in speed[sel].groupby("theta_deg"):
                        g = g.sort_values("run_time_s")
                        ax.plot(g["run_time_s"], 100 * np.abs(g[col].astype(float)), color=COLOURS[m],
                                lw=0.8, alpha=0.5)
                for _, r in speed[sel].iterrows():
                    ax.annotate(str(r["alias"]), (r["run_time_s"], 100 * abs(float(r[col]))), fontsize=6,
                                xytext=(3, 3), textcoords="offset points", color="0.3")
                n += int(sel.sum())
    if n == 0:
        ax.text(0.5, 0.5, "no errors to plot (no sweep reference, no measured values)",
                ha="center", va="center", transform=ax.transAxes)
    else:
        ax.set_xscale("log")
        ax.legend(fontsize=8)
    ax.set_xlabel("run time (s)")
    ax.set_ylabel("|error of Fc| (%)")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def field_snapshot(path, ex: dict):
    """Last frame: phase and damage of every node (scatter, µm)."""
    fr = ex.get("last_frame")
    if fr is None or "position_m" not in fr:
        return None
    pos = np.asarray(fr["position_m"], dtype=np.float64)[:, :2] * 1e6
    alive = np.asarray(fr["alive"], bool) if "alive" in fr else np.ones(pos.shape[0], bool)
    plt = _plt()
    from matplotlib.colors import ListedColormap

    # the view: the bulk of the live nodes (0.2–99.8 percentiles, +10 %), not a few fragments
    # thrown far off (FEM debris, loose particles), which would shrink the scene to a corner
    live = pos[alive] if alive.any() else pos
    lo = np.percentile(live, 0.2, axis=0) if len(live) else np.zeros(2)
    hi = np.percentile(live, 99.8, axis=0) if len(live) else np.ones(2)
    pad = 0.1 * np.maximum(hi - lo, 1.0)
    lo, hi = lo - pad, hi + pad
    outside = int(np.sum(np.any((live < lo) | (live > hi), axis=1)))
    span = hi - lo
    panel_w = float(np.clip(4.2 * span[0] / max(span[1], 1e-9), 2.5, 7.0))  # equal axes: follow the domain
    fig, axes = plt.subplots(1, 2, figsize=(2 * panel_w + 2.6, 4.6), constrained_layout=True, sharey=True)
    size = max(0.2, min(6.0, 2.0e4 / max(pos.shape[0], 1)))
    if "phase" in fr:
        ph = np.asarray(fr["phase"])[alive]
        cmap = ListedColormap(["#e0b040", "#303030", "#8fb0d0"])
        sc = axes[0].scatter(pos[alive, 0], pos[alive, 1], c=ph, s=size, cmap=cmap, vmin=-0.5, vmax=2.5,
                             linewidths=0, rasterized=True)
        cb = fig.colorbar(sc, ax=axes[0], ticks=[0, 1, 2], shrink=0.8)
        cb.ax.set_yticklabels(["matrix", "fibre", "EHM"])
    axes[0].set_title("phase")
    if "damage" in fr:
        dm = np.asarray(fr["damage"], dtype=np.float64)[alive]
        sc = axes[1].scatter(pos[alive, 0], pos[alive, 1], c=dm, s=size, cmap="inferno_r", vmin=0, vmax=1,
                             linewidths=0, rasterized=True)
        fig.colorbar(sc, ax=axes[1], shrink=0.8, label="damage")
    axes[1].set_title("damage")
    outline, txy = ex.get("tool_outline_um"), ex.get("tool_xy_um")
    if outline is not None and txy is not None:
        o = np.asarray(outline, dtype=np.float64)
        for ax in axes:
            ax.fill(o[:, 0] + txy[0], o[:, 1] + txy[1], color="0.6", alpha=0.5, lw=0.8, ec="0.3")
    for ax in axes:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    t = fr.get("time_s")
    fig.suptitle(f"{ex['alias']}: last frame" + (f", t = {float(t):.3g} s" if t is not None else "")
                 + (f" ({outside} nodes outside the view)" if outside else ""))
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x (µm)")
    axes[0].set_ylabel("y (µm)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def all_plots(out_dir, forces, extras, speed, measured) -> dict:
    """Every plot of the report under OUT/plots/; {name: path or [paths]}."""
    d = Path(out_dir) / "plots"
    d.mkdir(parents=True, exist_ok=True)
    out = {"forces_vs_theta": forces_vs_theta(d / "forces_vs_theta.png", forces, measured),
           "speed_vs_error": speed_vs_error(d / "speed_vs_error.png", speed),
           "histories": [], "snapshots": []}
    for ex in extras:
        name = _safe(ex["alias"])
        p = force_history(d / f"history_{name}.png", ex)
        if p is not None:
            out["histories"].append(p)
        p = field_snapshot(d / f"snapshot_{name}.png", ex)
        if p is not None:
            out["snapshots"].append(p)
    return out
