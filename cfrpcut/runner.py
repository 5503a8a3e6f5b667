"""Run one validated case: build the scene, run the method's solver, write the result file.

Dispatch by `method.kind`:
- sph (2D): the SPH solver (`cfrpcut.sph.method.run_sph`) writes /history, /frames,
  /summary and notes in /provenance that the EHM zone is SPH particles with EHM properties;
- fem: no solver is wired in yet; the file holds /config, /provenance and /scene and
  /summary says that no solver ran.
The environment variable CFRPCUT_SOLVER=none forces the scene-only path (fast CLI tests).
"""

from __future__ import annotations

import math
import os
import shutil
import time
from pathlib import Path

import numpy as np

from cfrpcut.config import Case, case_to_yaml

SOLVER_STATUS = ("sph (2D): the SPH solver runs; fem: scene only, no solver is wired in yet "
                 "(CFRPCUT_SOLVER=none: scene only for every method)")
SCENE_ONLY_STATUS = "scene only: no solver is wired in yet for this method"


class RunError(Exception):
    """A user-facing failure of a run (e.g. an unwritable output directory); one line."""


def result_path(case: Case, out_dir: str | Path) -> Path:
    return Path(out_dir) / f"{case.name}.h5"


def _is_writable(d: Path) -> bool:
    return os.access(d, os.W_OK | os.X_OK)


def check_output_dir(out_dir: str | Path) -> Path:
    """Create the output directory if needed and check that it is writable (before any work)."""
    d = Path(out_dir)
    if d.exists() and not d.is_dir():
        raise RunError(f"{d}: the output path exists and is not a directory")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RunError(f"{d}: cannot create the output directory ({e.strerror})") from None
    if not _is_writable(d):
        raise RunError(f"{d}: the output directory is not writable")
    return d


# per node and frame: position, velocity (dim each), phase, damage, eps_pl, von Mises, alive
_FRAME_SCALARS = 5
# /history columns (DESIGN "Results": time, displacement, Fc, Ft, 9 energies, margin)
_HISTORY_COLUMNS = 16


def estimate_result_bytes(case: Case, scene) -> int:
    """Upper estimate of the result file size from the output settings (before compression).

    Nodes: micro zone area / resolution² plus the rest of the workpiece / EHM size² (3D: times
    the strip width / resolution). Steps: (cut length + start gap) / (s·v·dt), dt from the
    fibre's axial wave speed √(E1/ρ) and the method's CFL — the same scale as the solvers'.
    """
    res = case.resolution_um
    wp, micro = scene.workpiece, scene.micro_zone
    a_micro = micro.width * micro.height
    a_rest = max(0.0, wp.width * wp.height - a_micro)
    n = a_micro / res ** 2 + a_rest / case.workpiece.ehm_element_size_um ** 2
    if case.dimension == 3:
        z0, z1 = scene.strip_z_um
        n *= max(1.0, (z1 - z0) / res)
    f = case.materials.fibre
    c = math.sqrt(f.E1_GPa * 1e9 / (f.density_kg_per_m3 * case.time_scaling.mass_factor))
    m = case.method
    length = (m.h_factor * m.spacing_um) if m.kind == "sph" else m.seed_um
    dt = m.cfl * length * 1e-6 / c
    steps = (case.cut.length_um + case.cut.start_gap_um) * 1e-6 / (case.tool_speed_m_per_s * dt)
    value_bytes = 4 if case.output.frames_float32 else 8
    frames = case.output.n_frames * n * (2 * case.dimension + _FRAME_SCALARS) * value_bytes
    history = steps / case.output.history_interval_steps * _HISTORY_COLUMNS * 8
    return int(frames + history + 1_000_000)


def check_free_space(out_dir: Path, needed: int) -> None:
    free = shutil.disk_usage(out_dir).free
    if free < 2 * needed:  # the partial file and the final one never coexist, but leave room
        raise RunError(f"{out_dir}: only {free / 1e6:.0f} MB free, the result needs about "
                       f"{needed / 1e6:.0f} MB (output.n_frames, output.history_interval_steps)")


def _solver_for(case: Case) -> str:
    if os.environ.get("CFRPCUT_SOLVER", "").lower() == "none":
        return "none"
    if case.method.kind == "sph" and case.dimension == 2:
        return "sph"
    return "none"


def _progress_bar(case: Case, enabled: bool):
    """A rich progress bar (steps, cut length done, ETA) as a context manager yielding the
    callback progress(fraction, state); a no-op when disabled or not on a terminal."""
    import contextlib
    import sys

    if not enabled or not sys.stderr.isatty():
        return contextlib.nullcontext(None)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    total_um = case.cut.length_um + case.cut.start_gap_um

    @contextlib.contextmanager
    def bar():
        from cfrpcut.engine.layout import S_TOOL_X, S_TOOL_X0
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                      TimeElapsedColumn(), TimeRemainingColumn(), transient=False) as p:
            task = p.add_task(f"sph {case.name}", total=1.0, info="")

            def cb(frac, state):
                done_um = (float(state.sc[S_TOOL_X]) - float(state.sc[S_TOOL_X0])) * 1e6
                p.update(task, completed=frac,
                         info=f"step {state.step}  tool travel {done_um:.1f}/{total_um:.1f} µm")
            yield cb
    return bar()


def _run_sph(case: Case, d: Path, scene, t0: float) -> Path:
    from cfrpcut.results import hdf5, provenance
    from cfrpcut.sph.method import PROVENANCE_EHM, run_sph

    prov = provenance.collect(subcommand="run", case_name=case.name, solver="sph (2D)",
                              ehm_zone=PROVENANCE_EHM,
                              threads=int(os.environ.get("NUMBA_NUM_THREADS", "0") or 0))
    path = result_path(case, d)
    try:
        with hdf5.ResultWriter(path, config_yaml=case_to_yaml(case), provenance=prov, scene=scene,
                               frame_dtype=np.float32 if case.output.frames_float32 else None) as w:
            with _progress_bar(case, case.runtime.progress) as cb:
                summary = run_sph(case, w, progress=cb, scene=scene)
    except hdf5.ResultFileError as e:
        raise RunError(str(e)) from None
    except OSError as e:
        raise RunError(f"{path}: cannot write the result ({e.strerror or e})") from None
    if "health_failure" in summary:
        raise RunError(f"sph: {summary['health_failure']}; the result up to that step is in {path}")
    return path


def run_case(case: Case, out_dir: str | Path) -> Path:
    """Build the scene of `case`, run its solver (SPH 2D; others: scene only) and write
    `out_dir/<name>.h5`; return the file's path."""
    from cfrpcut.results import hdf5, provenance
    from cfrpcut.scene.zones import build_scene

    d = check_output_dir(out_dir)
    t0 = time.time()
    try:
        scene = build_scene(case)
    except ValueError as e:  # a geometric impossibility the schema did not catch; names fields
        raise RunError(f"scene: {e}") from None
    check_free_space(d, estimate_result_bytes(case, scene))
    if _solver_for(case) == "sph":
        from cfrpcut.engine.driver import HealthError
        try:
            return _run_sph(case, d, scene, t0)
        except HealthError as e:
            raise RunError(f"sph: {e.diagnosis}") from None
    summary = {
        "solver": SCENE_ONLY_STATUS,
        "complete_physics": False,
        "method": case.method.kind,
        "tool_speed_m_per_s": case.tool_speed_m_per_s,
        "scaled_speed_m_per_s": case.scaled_speed_m_per_s,
        "inertial_stress_ratio": case.inertial_stress_ratio,
        "steps": 0,
    }
    prov = provenance.collect(subcommand="run", case_name=case.name, solver=SCENE_ONLY_STATUS,
                              wall_time_s=time.time() - t0, steps=0)
    try:
        return hdf5.write_result(result_path(case, d), config_yaml=case_to_yaml(case),
                                 provenance=prov, scene=scene, summary=summary)
    except hdf5.ResultFileError as e:
        raise RunError(str(e)) from None
    except OSError as e:
        raise RunError(f"{result_path(case, d)}: cannot write the result "
                       f"({e.strerror or e})") from None
