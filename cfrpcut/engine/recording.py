"""Drive a method's block loop into a result writer: frames at equal time targets, the
history flushed as it grows, progress and checkpoints after every block, and a health
failure kept as the last good state. Shared by the SPH and FEM methods (run_sph, run_fem)."""

from __future__ import annotations

import time

import numpy as np

from cfrpcut.engine import layout as L
from cfrpcut.engine.driver import HealthError, run

# engine history columns written under their own names/units below (not as energies)
_HIST_SKIP = {"step", "time_s", "dt_s", "tool_x_m", "tool_y_m", "Fx_N", "Fy_N", "Fc_N", "Ft_N",
              "Rx_N", "Ry_N", "max_penetration_m", "n_contact"}


def history_columns(h: np.ndarray, tool_x0: float, tool_y0: float) -> dict:
    """/history datasets from engine history rows (2D: per unit width)."""
    c = L.HCOL
    out = {
        "step": h[:, c["step"]].astype(np.int64),
        "time_s": h[:, c["time_s"]],
        "dt_s": h[:, c["dt_s"]],
        "tool_displacement_m": np.hypot(h[:, c["tool_x_m"]] - tool_x0, h[:, c["tool_y_m"]] - tool_y0),
        "tool_x_m": h[:, c["tool_x_m"]],
        "tool_y_m": h[:, c["tool_y_m"]],
        "Fc_N_per_mm": h[:, c["Fc_N"]] * 1e-3,   # N/m → N/mm
        "Ft_N_per_mm": h[:, c["Ft_N"]] * 1e-3,
        "Rx_N_per_mm": h[:, c["Rx_N"]] * 1e-3,
        "Ry_N_per_mm": h[:, c["Ry_N"]] * 1e-3,
        "max_penetration_m": h[:, c["max_penetration_m"]],
        "n_contact": h[:, c["n_contact"]].astype(np.int64),
    }
    for name in L.HISTORY_COLUMNS:
        if name not in _HIST_SKIP and name.endswith("_J"):
            out[name + "_per_m"] = h[:, c[name]]        # J/m (per unit width)
    return out


def drive_to_writer(st, block, *, t_end: float, n_frames: int, writer, frame,
                    progress=None, checkpoint=None) -> dict:
    """Run `block` on the engine state `st` to `t_end`, writing into an open ResultWriter.

    frame(): the current /frames entry; progress(fraction, state) after every block;
    checkpoint: a cfrpcut.checkpoint.Checkpointer (writer = checkpoint.wrap(result writer)),
    whose restore() loads a resumed state and replays its frames. Returns compile_s, run_s,
    the /history columns and `failure` (the health diagnosis, or None)."""
    x0, y0 = float(st.sc[L.S_TOOL_X0]), float(st.sc[L.S_TOOL_Y0])
    # compile (or load the cache) and the initial force evaluation: the first block of 1 step
    tc = time.perf_counter()
    run(st, block, n_steps=1, block_steps=1)
    compile_s = time.perf_counter() - tc
    k0 = checkpoint.restore(st) if checkpoint is not None else None  # frame target to go on with
    if n_frames and k0 is None:
        writer.add_frame(frame())
    rows_written = 0

    def flush():
        nonlocal rows_written
        h = st.history_array()
        if h.shape[0] > rows_written:
            writer.append_history(history_columns(h[rows_written:], x0, y0))
            rows_written = h.shape[0]

    def on_block(s):
        if progress is not None:
            progress(min(1.0, s.time / t_end), s)
        if checkpoint is not None:
            checkpoint.after_block(s)  # checkpoint when due; on SIGINT/SIGTERM save and stop

    tr = time.perf_counter()
    targets = [t_end * (k + 1) / max(n_frames - 1, 1) for k in range(max(n_frames - 1, 1))]
    failure = None
    for tk in targets[k0 or 0:]:
        try:
            run(st, block, t_end=tk, block_wall_s=2.0, on_block=on_block)
        except HealthError as e:
            # keep what was computed: the state is the last good one; its frame and the
            # history up to it are written, /summary names the failure
            failure = e.diagnosis
        flush()
        if n_frames:
            writer.add_frame(frame())
        if failure is not None:
            break
    run_s = time.perf_counter() - tr
    flush()
    return {"compile_s": compile_s, "run_s": run_s, "failure": failure,
            "history": history_columns(st.history_array(), x0, y0)}


def finish_summary(summary: dict, failure, t_end: float) -> dict:
    """Mark a summary whose run ended on a health failure."""
    if failure is not None:
        summary["complete_physics"] = False
        summary["health_failure"] = failure
        summary["t_end_s"] = t_end
    return summary
