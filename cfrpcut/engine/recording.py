"""Drive a method's block loop into a result writer: frames at equal time targets (each
measured by the run's surface monitor as it is written), the history flushed as it grows,
progress and checkpoints after every block, a health failure kept as the last good state,
and the optional stop once the run is steady (DESIGN.md "Steady"; docs/analysis.md "During
the run"). Shared by the SPH and FEM methods (run_sph, run_fem)."""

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


class _SteadyNow(Exception):
    """The run became steady at history row `index` (internal to drive_to_writer)."""

    def __init__(self, index: int):
        super().__init__(index)
        self.index = index


class _StopCheck:
    """DESIGN.md "Steady" at every new history sample (analysis.monitor.first_steady_sample),
    after every block or after every frame interval; keeps the state at the start of the
    stretch just checked, so that the run can be put back there and re-run, by step number,
    to the first steady sample exactly."""

    def __init__(self, st, rule, monitor, x0: float, y0: float):
        self.rule, self.monitor, self.x0, self.y0 = rule, monitor, x0, y0
        self.n_eval = st.history_array().shape[0]  # samples before (a resume) were checked
        self.snap = None

    def snapshot(self, st) -> None:
        self.snap = st.copy()

    def check(self, st) -> None:
        from cfrpcut.analysis.monitor import first_steady_sample

        h = st.history_array()
        if h.shape[0] <= self.n_eval:
            return
        c = L.HCOL
        x_um = np.hypot(h[:, c["tool_x_m"]] - self.x0, h[:, c["tool_y_m"]] - self.y0) * 1e6
        rec = self.monitor.recovery_converged() if self.monitor is not None else None
        j = first_steady_sample(x_um, h[:, c["Fc_N"]] * 1e-3, self.rule, self.n_eval, rec)
        self.n_eval = h.shape[0]
        if j is not None:
            raise _SteadyNow(j)

    def rerun_to(self, st, block, index: int, run_kw: dict) -> dict:
        """Put the state back to the last snapshot and run to the step of history row `index`."""
        c = L.HCOL
        row = st.history_array()[index]
        step = int(row[c["step"]])
        st.assign(self.snap)
        if step > st.step:
            run(st, block, n_steps=step - st.step, **run_kw)
        h = st.history_array()
        if st.step != step or int(h[-1, c["step"]]) != step:  # the arithmetic is by step number
            raise RuntimeError(f"steady stop: the re-run to step {step} ended at step {st.step}")
        travel = float(np.hypot(h[-1, c["tool_x_m"]] - self.x0, h[-1, c["tool_y_m"]] - self.y0)) * 1e6
        return {"step": step, "travel_um": travel, "time_s": float(st.time)}


def _replay_into(monitor, checkpoint) -> None:
    """A resumed run: measure the frames written before the interruption (the checkpoint keeps
    a copy of each, `checkpoint.FrameRecorder`), so that the recovery sees the whole run."""
    for i in range(int(checkpoint.frames_written)):
        with np.load(checkpoint.dir / f"frame-{i:05d}.npz", allow_pickle=False) as z:
            monitor.observe({k: (z[k][()].item() if z[k].ndim == 0 else z[k].copy()) for k in z.files})


def drive_to_writer(st, block, *, t_end: float, n_frames: int, writer, frame,
                    progress=None, checkpoint=None, monitor=None, stop=None,
                    stop_check: str = "block", block_steps: int | None = None) -> dict:
    """Run `block` on the engine state `st` to `t_end`, writing into an open ResultWriter.

    frame(): the current /frames entry; progress(fraction, state) after every block;
    checkpoint: a cfrpcut.checkpoint.Checkpointer (writer = checkpoint.wrap(result writer)),
    whose restore() loads a resumed state and replays its frames. monitor: an
    `analysis.monitor.SurfaceMonitor` that measures every frame written. stop: an
    `analysis.monitor.SteadyRule` to end the run at the first history sample at which it is
    steady (DESIGN.md; `cut.stop_when_steady`), checked after every block or every frame
    interval (`stop_check`): the run is put back to the start of the stretch checked and
    re-run to that sample's step, so where it stops depends on step numbers only, not on the
    blocking (docs/analysis.md "During the run"). block_steps: fixed steps per block (tests).
    Returns compile_s, run_s, the /history columns, `failure` (the health diagnosis, or None)
    and `stopped` ({step, travel_um, time_s} of a steady stop, or None)."""
    if stop_check not in ("block", "frame"):
        raise ValueError(f"stop_check = {stop_check!r}: must be 'block' or 'frame'")
    x0, y0 = float(st.sc[L.S_TOOL_X0]), float(st.sc[L.S_TOOL_Y0])
    # compile (or load the cache) and the initial force evaluation: the first block of 1 step
    tc = time.perf_counter()
    run(st, block, n_steps=1, block_steps=1)
    compile_s = time.perf_counter() - tc
    k0 = checkpoint.restore(st) if checkpoint is not None else None  # frame target to go on with
    if monitor is not None and k0 is not None:
        _replay_into(monitor, checkpoint)

    def add_frame():
        fr = frame()
        writer.add_frame(fr)
        if monitor is not None:
            monitor.observe(fr)

    if n_frames and k0 is None:
        add_frame()
    rows_written = 0
    checker = _StopCheck(st, stop, monitor, x0, y0) if stop is not None else None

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

    def on_block_checked(s):
        on_block(s)
        checker.check(s)  # raises _SteadyNow at a steady sample
        checker.snapshot(s)  # the next block starts here

    run_kw = {"block_wall_s": 2.0, "block_steps": block_steps, "on_block": on_block}
    tr = time.perf_counter()
    targets = [t_end * (k + 1) / max(n_frames - 1, 1) for k in range(max(n_frames - 1, 1))]
    failure = stopped = None
    for tk in targets[k0 or 0:]:
        try:
            try:
                if checker is not None:
                    checker.snapshot(st)
                    if stop_check == "block":
                        run(st, block, t_end=tk, **{**run_kw, "on_block": on_block_checked})
                    else:
                        run(st, block, t_end=tk, **run_kw)
                        checker.check(st)
                else:
                    run(st, block, t_end=tk, **run_kw)
            except _SteadyNow as s:
                stopped = checker.rerun_to(st, block, s.index, run_kw)
        except HealthError as e:
            # keep what was computed: the state is the last good one; its frame and the
            # history up to it are written, /summary names the failure
            failure = e.diagnosis
        flush()
        if n_frames:
            add_frame()
        if failure is not None or stopped is not None:
            break
    run_s = time.perf_counter() - tr
    flush()
    return {"compile_s": compile_s, "run_s": run_s, "failure": failure, "stopped": stopped,
            "history": history_columns(st.history_array(), x0, y0)}


def finish_summary(summary: dict, failure, t_end: float) -> dict:
    """Mark a summary whose run ended on a health failure."""
    if failure is not None:
        summary["complete_physics"] = False
        summary["health_failure"] = failure
        summary["t_end_s"] = t_end
    return summary
