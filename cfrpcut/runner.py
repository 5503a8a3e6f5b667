"""Run one validated case: build the scene, run the method's solver, write the result file.

Dispatch by `method.kind`:
- sph (2D): the SPH solver (`cfrpcut.sph.method.run_sph`) writes /history, /frames,
  /summary and notes in /provenance that the EHM zone is SPH particles with EHM properties;
- fem (2D): the FEM solver (`cfrpcut.fem.method.run_fem`) writes the same, with the element
  connectivity and status in the frames;
- 3D: no solver yet; the file holds /config, /provenance and /scene and /summary says that
  no solver ran.
The environment variable CFRPCUT_SOLVER=none forces the scene-only path (fast CLI tests).
Checkpoints, `resume`, SIGINT/SIGTERM and stale partial output: cfrpcut.checkpoint
(docs/checkpoints.md).
"""

from __future__ import annotations

import math
import os
import shutil
import time
from pathlib import Path

import numpy as np

from cfrpcut.config import Case, case_to_yaml
from cfrpcut.locks import exclusive


class RunError(Exception):
    """A user-facing failure of a run (e.g. an unwritable output directory); one line."""


def result_path(case: Case, out_dir: str | Path) -> Path:
    return Path(out_dir) / f"{case.name}.h5"


def _is_writable(d: Path) -> bool:
    return os.access(d, os.W_OK | os.X_OK)


def check_output_dir(out_dir: str | Path) -> Path:
    """Create the output directory if needed and check that it is writable (before any work)."""
    d = Path(out_dir)
    try:
        if d.exists() and not d.is_dir():
            raise RunError(f"{d}: the output path exists and is not a directory")
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # also a parent that cannot be entered (exists() raises then)
        raise RunError(f"{d}: cannot create the output directory ({e.strerror})") from None
    if not _is_writable(d):
        raise RunError(f"{d}: the output directory is not writable")
    return d


# per node and frame: position, velocity (dim each), phase, damage, eps_pl, von Mises, alive
_FRAME_SCALARS = 5
# /history columns (DESIGN "Results": time, displacement, Fc, Ft, 9 energies, margin)
_HISTORY_COLUMNS = 16


def _size_scales(case: Case, scene) -> tuple[float, float]:
    """(nodes, steps) estimates of a run, see estimate_result_bytes."""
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
    return n, steps


def estimate_result_bytes(case: Case, scene) -> int:
    """Upper estimate of the result file size from the output settings (before compression).

    Nodes: micro zone area / resolution² plus the rest of the workpiece / EHM size² (3D: times
    the strip width / resolution). Steps: (cut length + start gap) / (s·v·dt), dt from the
    fibre's axial wave speed √(E1/ρ) and the method's CFL — the same scale as the solvers'.
    """
    n, steps = _size_scales(case, scene)
    value_bytes = 4 if case.output.frames_float32 else 8
    frames = case.output.n_frames * n * (2 * case.dimension + _FRAME_SCALARS) * value_bytes
    history = steps / case.output.history_interval_steps * _HISTORY_COLUMNS * 8
    return int(frames + history + 1_000_000)


# bytes per node of a checkpoint's state.npz (engine + SPH arrays): 1335–1350 measured on the
# quickstart and configs/sph-2d-0deg.yaml (docs/checkpoints.md); rounded up
_CHECKPOINT_BYTES_PER_NODE = 1500


def estimate_checkpoint_bytes(case: Case, scene) -> int:
    """Upper estimate of a checkpoint (docs/checkpoints.md): the state, the whole engine
    history (every column, float64) and a copy of the frames (in the result's dtype)."""
    from cfrpcut.engine.layout import NHIST

    n, steps = _size_scales(case, scene)
    value_bytes = 4 if case.output.frames_float32 else 8
    frames = case.output.n_frames * n * (2 * case.dimension + _FRAME_SCALARS) * value_bytes
    history = steps / case.output.history_interval_steps * NHIST * 8
    return int(n * _CHECKPOINT_BYTES_PER_NODE + frames + history)


# resident memory of a run: the RSS grows by 3.7 kB per SPH particle and 4.2 kB per FE node
# (200 steps of the quickstart at 2 / 1 / 0.5 µm and of fem-2d-0deg at 1 / 0.5 µm, 2026-12-23);
# `_size_scales` counts 1.0–1.7 × too few nodes (SPH at 0.5 µm: 21 000 particles against
# 12 621), so 8 kB per counted node; on top of ~250 MB for Python, Numba and the libraries
_MEMORY_BYTES_PER_NODE = 8000
_MEMORY_BASE_BYTES = 250_000_000


def _available_memory() -> int | None:
    """MemAvailable of /proc/meminfo (Linux), None where unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_memory(case: Case, scene) -> None:
    """Refuse, before any work, a scene whose run would need more memory than is available."""
    n, _ = _size_scales(case, scene)
    need = _MEMORY_BASE_BYTES + n * _MEMORY_BYTES_PER_NODE
    have = _available_memory()
    if have is not None and need > have:
        res = "method.spacing_um" if case.method.kind == "sph" else "method.seed_um"
        raise RunError(f"{res} = {case.resolution_um:g} µm: about {n:.3g} nodes, needing about "
                       f"{need / 1e9:.1f} GB of memory, with {have / 1e9:.1f} GB available; "
                       f"use a coarser resolution or a smaller scene")


def check_free_space(out_dir: Path, needed: int, what: str = "the result needs") -> None:
    free = shutil.disk_usage(out_dir).free
    if free < 2 * needed:  # the partial file and the final one never coexist, but leave room
        raise RunError(f"{out_dir}: only {free / 1e6:.3g} MB free, {what} about "
                       f"{needed / 1e6:.3g} MB and the run asks for twice that free "
                       f"(output.n_frames, output.history_interval_steps)")


def solver_for(case: Case) -> str:
    if os.environ.get("CFRPCUT_SOLVER", "").lower() == "none":
        return "none"
    if case.dimension == 2:
        return case.method.kind  # "sph" or "fem"
    return "none"


def scene_only_status(case: Case) -> str:
    if case.dimension == 2:
        return "scene only: the solver is switched off (CFRPCUT_SOLVER=none)"
    return "scene only: no 3D solver yet"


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
            task = p.add_task(f"{case.method.kind} {case.name}", total=1.0, info="")

            def cb(frac, state):
                done_um = (float(state.sc[S_TOOL_X]) - float(state.sc[S_TOOL_X0])) * 1e6
                p.update(task, completed=frac,
                         info=f"step {state.step}  tool travel {done_um:.1f}/{total_um:.1f} µm")
            yield cb
    return bar()


def _say(message: str) -> None:
    """Messages of a run about its checkpoints and stale output (stdout; a campaign's log)."""
    print(message, flush=True)


def apply_threads(case: Case) -> int:
    """Set Numba's thread count from `runtime.threads` (null: all of Numba's threads, i.e.
    NUMBA_NUM_THREADS or the cores; more than that is capped); returns the count in use."""
    import numba

    from cfrpcut.campaign.executors import set_threads

    if case.runtime.threads is not None:
        set_threads(int(case.runtime.threads))
    return int(numba.get_num_threads())


def _run_solver(kind: str, case: Case, d: Path, scene, t0: float, ck, progress=None) -> Path:
    from cfrpcut.results import hdf5, provenance
    if kind == "sph":
        from cfrpcut.sph.method import PROVENANCE_EHM
        from cfrpcut.sph.method import run_sph as run_method
    else:
        from cfrpcut.fem.method import PROVENANCE_EHM
        from cfrpcut.fem.method import run_fem as run_method

    prov = provenance.collect(subcommand="run", case_name=case.name, solver=f"{kind} (2D)",
                              ehm_zone=PROVENANCE_EHM, threads=apply_threads(case))
    path = result_path(case, d)
    try:
        with hdf5.ResultWriter(path, config_yaml=case_to_yaml(case), provenance=prov, scene=scene,
                               frame_dtype=np.float32 if case.output.frames_float32 else None) as w:
            with _progress_bar(case, case.runtime.progress and progress is None) as bar:
                cb = _both(bar, progress)
                summary = run_method(case, ck.wrap(w), progress=cb, scene=scene, checkpoint=ck)
                if ck.resume_meta is not None:
                    w.update_provenance(resumed_from_step=int(ck.resume_meta["step"]))
    except hdf5.ResultFileError as e:
        raise RunError(str(e)) from None
    except OSError as e:
        raise RunError(f"{path}: cannot write the result ({e.strerror or e})") from None
    ck.discard()  # the result is in place (complete or with its health failure): not needed
    if "health_failure" in summary:
        raise RunError(f"{kind}: {summary['health_failure']}; the result up to that step is in {path}")
    return path


def _both(a, b):
    if a is None or b is None:
        return a if b is None else b

    def cb(frac, state):
        a(frac, state)
        b(frac, state)
    return cb


def with_xdmf(path: Path) -> Path:
    """Write the ParaView index `NAME.xdmf` (+ `NAME.xdmf.h5`) beside a complete result with
    frames (cfrpcut.results.xdmf); a failure to index is reported, never fails the run."""
    from cfrpcut.results.xdmf import write_xdmf

    try:
        write_xdmf(path)
    except (OSError, ValueError, KeyError) as e:
        _say(f"note: no XDMF index for {path.name}: {e}")
    return path


def run_case(case: Case, out_dir: str | Path, *, resume: bool = False, progress=None) -> Path:
    """Build the scene of `case`, run its solver (SPH or FEM in 2D; 3D: scene only) and write
    `out_dir/<name>.h5` (and, for a solver's result, its ParaView index `<name>.xdmf`);
    return the result's path.

    Stale output of an interrupted or killed run (`.NAME.h5.partial`, the checkpoint
    `.NAME.ckpt/`) is detected and reported: resume=True continues from the checkpoint
    ("resumed from step N"; refused with RunError for another config), otherwise the run
    restarts from step 0 and removes it (cfrpcut.checkpoint, docs/checkpoints.md).
    progress(fraction, state) is called after every block (replaces the progress bar).
    SIGINT/SIGTERM while stepping write a checkpoint and raise
    `cfrpcut.checkpoint.RunInterrupted` (a KeyboardInterrupt); nothing under the final name.
    One run at a time per result name and output directory (a lock, `.NAME.lock` while it
    runs): a second is refused with RunError."""
    d = check_output_dir(out_dir)
    path = result_path(case, d)
    if path.exists() and not path.is_file():
        raise RunError(f"{path}: the result's name is taken by something that is not a file; "
                       f"move it or use another --out")
    lock = d / f".{case.name}.lock"
    with exclusive(lock, f"{d}: another run is writing {path.name} here (lock {lock}); "
                         f"wait for it to end or use another --out", RunError, remove=True):
        return _run_locked(case, d, path, resume, progress)


def _run_locked(case: Case, d: Path, path: Path, resume: bool, progress) -> Path:
    from cfrpcut import checkpoint as C
    from cfrpcut.results import hdf5, provenance
    from cfrpcut.scene.zones import build_scene

    t0 = time.time()
    with C.on_signals():  # scene, mesh, stale output: a signal stops the run at once
        try:
            scene = build_scene(case)
        except ValueError as e:  # a geometric impossibility the schema did not catch; names fields
            raise RunError(f"scene: {e}") from None
        try:
            resume_meta = C.clean_stale(case, d, path, hdf5.partial_path(path), resume, _say)
        except C.CheckpointError as e:
            raise RunError(str(e)) from None
    kind = solver_for(case)
    if kind == "fem":
        import importlib.util
        if importlib.util.find_spec("gmsh") is None:  # before any work, not a traceback later
            raise RunError("method.kind = fem: the FEM mesher needs gmsh, an optional "
                           "dependency: pip install 'cfrpcut[fem]'")
    if kind != "none":  # the result and its checkpoint (removed at the end)
        check_memory(case, scene)
        check_free_space(d, estimate_result_bytes(case, scene) + estimate_checkpoint_bytes(case, scene),
                         "the result and its checkpoint need")
    else:
        check_free_space(d, estimate_result_bytes(case, scene))
    if kind != "none":
        from cfrpcut.engine.driver import HealthError
        from cfrpcut.fem.mesh import MeshError
        try:
            ck = C.Checkpointer(case, d, resume_meta=resume_meta, say=_say)
            with ck.signals():
                return with_xdmf(_run_solver(kind, case, d, scene, t0, ck, progress))
        except HealthError as e:
            raise RunError(f"{kind}: {e.diagnosis}") from None
        except MeshError as e:
            raise RunError(f"{kind}: {e}") from None
        except C.CheckpointError as e:
            raise RunError(str(e)) from None
    if resume_meta is not None:
        _say("--resume: this method has no checkpoints; starting from the beginning")
    status = scene_only_status(case)
    summary = {
        "solver": status,
        "complete_physics": False,
        "method": case.method.kind,
        "tool_speed_m_per_s": case.tool_speed_m_per_s,
        "scaled_speed_m_per_s": case.scaled_speed_m_per_s,
        "inertial_stress_ratio": case.inertial_stress_ratio,
        "steps": 0,
    }
    prov = provenance.collect(subcommand="run", case_name=case.name, solver=status,
                              wall_time_s=time.time() - t0, steps=0)
    try:
        return hdf5.write_result(result_path(case, d), config_yaml=case_to_yaml(case),
                                 provenance=prov, scene=scene, summary=summary)
    except hdf5.ResultFileError as e:
        raise RunError(str(e)) from None
    except OSError as e:
        raise RunError(f"{result_path(case, d)}: cannot write the result "
                       f"({e.strerror or e})") from None
