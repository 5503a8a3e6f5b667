"""Run one validated case: build the scene and write the result file.

Today no solver is wired in: `run_case` builds the scene (fibre layout, tool, zones) and writes
an HDF5 file with `/config`, `/provenance` and `/scene`; `/summary` says that no solver ran.
The SPH and FEM solvers plug in here when they land.
"""

from __future__ import annotations

import math
import os
import shutil
import time
from pathlib import Path

from cfrpcut.config import Case, case_to_yaml

SOLVER_STATUS = "scene only: no solver is wired in yet (the SPH and FEM solvers come later)"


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


def run_case(case: Case, out_dir: str | Path) -> Path:
    """Build the scene of `case` and write `out_dir/<name>.h5`; return the file's path."""
    from cfrpcut.results import hdf5, provenance
    from cfrpcut.scene.zones import build_scene

    d = check_output_dir(out_dir)
    t0 = time.time()
    try:
        scene = build_scene(case)
    except ValueError as e:  # a geometric impossibility the schema did not catch; names fields
        raise RunError(f"scene: {e}") from None
    check_free_space(d, estimate_result_bytes(case, scene))
    summary = {
        "solver": SOLVER_STATUS,
        "complete_physics": False,
        "method": case.method.kind,
        "tool_speed_m_per_s": case.tool_speed_m_per_s,
        "scaled_speed_m_per_s": case.scaled_speed_m_per_s,
        "inertial_stress_ratio": case.inertial_stress_ratio,
        "steps": 0,
    }
    prov = provenance.collect(subcommand="run", case_name=case.name, solver=SOLVER_STATUS,
                              wall_time_s=time.time() - t0, steps=0)
    try:
        return hdf5.write_result(result_path(case, d), config_yaml=case_to_yaml(case),
                                 provenance=prov, scene=scene, summary=summary)
    except hdf5.ResultFileError as e:
        raise RunError(str(e)) from None
    except OSError as e:
        raise RunError(f"{result_path(case, d)}: cannot write the result "
                       f"({e.strerror or e})") from None
