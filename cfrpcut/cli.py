"""The `cfrpcut` command line (Typer).

User errors — a bad case file, a bad override, a missing or damaged file — print one line
``error: ...`` on stderr and exit with code 2, with nothing written; never a traceback.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from cfrpcut import __version__
from cfrpcut.config import Case, ConfigError, case_to_yaml, load_case

app = typer.Typer(
    name="cfrpcut",
    help="Micro-scale orthogonal cutting of UD-CFRP with SPH and FEM.\n\n"
         "Example: cfrpcut init --method sph --orientation 45 > case.yaml && "
         "cfrpcut run case.yaml --out results",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

EXIT_USER_ERROR = 2

SetOption = Annotated[
    Optional[list[str]],
    typer.Option("--set", metavar="PATH=VALUE",
                 help="Override a field, e.g. --set tool.rake_deg=20 (repeatable; the value is "
                      "YAML; validated like the file; method.kind replaces the method block)."),
]


def fail(message: str) -> None:
    """Print a one-line user error and exit with code 2."""
    typer.echo(f"error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def _load(config: Path, overrides: list[str] | None) -> Case:
    try:
        return load_case(config, overrides or [])
    except ConfigError as e:
        fail(str(e))
        raise  # unreachable


def _version(value: bool) -> None:
    if value:
        typer.echo(f"cfrpcut {__version__}")
        raise typer.Exit(0)


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Micro-scale orthogonal cutting of UD-CFRP with SPH and FEM.

    Example: cfrpcut init --method sph --orientation 45 > case.yaml; cfrpcut run case.yaml
    """


def _case_lines(case: Case) -> list[str]:
    wp, cut = case.workpiece, case.cut
    return [
        f"case {case.name}: {case.method.kind.upper()} {case.dimension}D, "
        f"θ = {wp.fibre_orientation_deg:g}°, depth of cut {cut.depth_um:g} µm, "
        f"{case.resolution_path.split('.')[-1]} {case.resolution_um:g} µm",
        f"  cut length {cut.length_um:.1f} µm, micro zone {wp.micro_zone_depth_um:g} µm below "
        f"the cutting plane, {wp.ahead_um:g} µm ahead",
        f"  tool speed {case.tool_speed_m_per_s:.3g} m/s (× {case.time_scaling.speed_factor:g}), "
        f"mass × {case.time_scaling.mass_factor:g}, scaled speed √f·s·v = "
        f"{case.scaled_speed_m_per_s:.3g} m/s, inertial stress "
        f"{100 * case.inertial_stress_ratio:.2g} % of the matrix yield",
    ]


@app.command()
def validate(
    config: Annotated[Path, typer.Argument(help="Case file (YAML).")],
    set_: SetOption = None,
    dump: Annotated[bool, typer.Option("--dump", help="Print the validated case as YAML "
                                                      "(every field, derived values filled).")] = False,
) -> None:
    """Check a case file (and overrides) and build its scene, without running a solver.

    Exits 0 if valid, 2 with a one-line error naming the field otherwise.

    Example: cfrpcut validate configs/quickstart.yaml --set workpiece.fibre_orientation_deg=45
    """
    from cfrpcut.scene.zones import build_scene

    case = _load(config, set_)
    try:
        scene = build_scene(case)  # the geometry must be buildable too (fast: no solver)
    except ValueError as e:
        fail(f"scene: {e}")
        return
    if dump:
        typer.echo(case_to_yaml(case), nl=False)
        return
    typer.echo(f"ok: {config}")
    for line in _case_lines(case):
        typer.echo(line)
    frac = getattr(scene, "micro_fibre_fraction", None)
    if frac is not None:
        typer.echo(f"  micro zone fibre fraction {frac:.3f} (requested "
                   f"{case.workpiece.fibre_volume_fraction:g}; the zone's own, not the layout's)")


@app.command()
def run(
    config: Annotated[Path, typer.Argument(help="Case file (YAML).")],
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Output directory "
                                                 "(default: output.directory of the case).")] = None,
    set_: SetOption = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue from the last checkpoint "
                                                          "in the output directory (refused if it "
                                                          "was written for another config).")] = False,
) -> None:
    """Run one case and write OUT/<name>.h5.

    2D cases run the SPH or FEM solver; 3D cases write the scene only. Checkpoints are written to
    OUT/.<name>.ckpt/ (the first within a minute of stepping); Ctrl-C or SIGTERM writes one
    and exits 130 / 143; `--resume` continues from it (docs/checkpoints.md).

    Example: cfrpcut run configs/quickstart.yaml --out results --set method.spacing_um=1.5
    """
    global _SKIP_FINALIZERS
    from cfrpcut.checkpoint import EXIT_SIGINT, RunInterrupted
    from cfrpcut.runner import RunError, run_case, scene_only_status, solver_for

    case = _load(config, set_)
    out_dir = out if out is not None else Path(case.output.directory)
    for line in _case_lines(case):
        typer.echo(line)
    if solver_for(case) == "none":
        typer.echo(f"note: {scene_only_status(case)}")
    try:
        path = run_case(case, out_dir, resume=resume)
    except (RunError, ConfigError) as e:
        fail(str(e))
        return
    except RunInterrupted as e:
        import shlex

        _SKIP_FINALIZERS = e.checkpoint is None
        typer.echo(f"error: {e}", err=True)
        if e.checkpoint is not None:
            cmd = ["cfrpcut", "run", str(config)]
            if out is not None:
                cmd += ["--out", str(out)]
            for item in set_ or []:
                cmd += ["--set", item]
            typer.echo(f"no result was written; resume with: {shlex.join(cmd + ['--resume'])}",
                       err=True)
        _note_earlier_result(case, out_dir)
        raise typer.Exit(e.exit_code) from None
    except KeyboardInterrupt:  # outside the run's own handlers (between its phases)
        _SKIP_FINALIZERS = True
        typer.echo("error: interrupted before stepping started; no result was written", err=True)
        _note_earlier_result(case, out_dir)
        raise typer.Exit(EXIT_SIGINT) from None
    typer.echo(f"wrote {path}")
    import h5py

    with h5py.File(path, "r") as f:
        summary = dict(f["summary"].attrs) if "summary" in f else {}
    for line in result_lines(summary):
        typer.echo(line)


def _note_earlier_result(case: Case, out_dir: Path) -> None:
    """After an interruption: a result under the final name is an earlier run's, say so."""
    from cfrpcut.runner import result_path

    p = result_path(case, out_dir)
    if p.is_file():
        typer.echo(f"note: {p} is the result of an earlier run, not of this one", err=True)


def _yes(flag) -> str:
    return "yes" if bool(flag) else "no"


def result_lines(s: dict) -> list[str]:
    """What a finished run found, in a few lines for the terminal, from its `/summary`
    (docs/results-format.md): the forces, the quasi-static flags, the surface, the damage
    depth and the summary's warning (`damage_note`). Empty for a scene-only result."""
    from cfrpcut.analysis.quasistatic import KE_IE_MAX, VISCOUS_MAX
    from cfrpcut.analysis.steady import STEADY_REL_TOL
    from cfrpcut.sph.method import COLLAPSED_VOLUME_RATIO

    if "Fc_mean_N_per_mm" not in s:
        return []
    num = lambda k: float(s.get(k, float("nan")))  # noqa: E731
    why = ""
    if math.isfinite(num("steady_rel_diff")):
        blocks = ", ".join(f"{v:.3g}" for v in s.get("Fc_block_means_N_per_mm", ()))
        why = (f" (the last two {num('steady_period_um'):.3g} µm blocks differ by "
               f"{100 * num('steady_rel_diff'):.1f} %, limit {100 * STEADY_REL_TOL:g} %"
               + (f"; block means {blocks})" if blocks else ")"))
    if math.isfinite(num("Fc_mean_N_per_mm")):
        lines = [f"  Fc {num('Fc_mean_N_per_mm'):.3g} ± {num('Fc_sem_N_per_mm'):.2g}, "
                 f"Ft {num('Ft_mean_N_per_mm'):.3g} ± {num('Ft_sem_N_per_mm'):.2g} N/mm "
                 f"(mean ± standard error over {num('Fc_window_start_um'):.0f}–"
                 f"{num('Fc_window_end_um'):.0f} µm of travel); "
                 f"steady Fc: {_yes(s.get('steady_forces'))}{why}"]
    elif not math.isfinite(num("Fc_mean_after_transient_N_per_mm")):
        lines = ["  no force means: the cut ended within the transient"]
    else:
        lines = [f"  Fc {num('Fc_mean_after_transient_N_per_mm'):.3g}, "
                 f"Ft {num('Ft_mean_after_transient_N_per_mm'):.3g} N/mm after the transient "
                 f"(from {num('after_transient_from_um'):.0f} µm of travel); no steady mean: the "
                 f"cut is shorter than two {num('steady_period_um'):.0f} µm blocks after it"]

    pct = 100.0 * num("ke_over_ie_share_above_limit")
    pct_txt = f"{pct:.0f}" if pct >= 1.0 or pct == 0.0 else f"{pct:.1g}"  # 0.3 %, not 0 %
    above = f", above it in {pct_txt} % of the samples" if math.isfinite(pct) else ""
    vr, w0 = num("viscous_ratio"), num("quasi_static_from_um")
    window = f"from {w0:.3g} µm of travel on" if math.isfinite(w0) else "in the window"
    vr_txt = (f"{vr:.2g}" if math.isfinite(vr) else
              f"not defined (no plastic, damage or viscous dissipation {window})" if math.isnan(vr)
              else f"infinite (viscous dissipation but no plastic or damage work {window})")
    if s.get("quasi_static_samples", 2) < 2:
        lines.append(f"  quasi-static: not evaluated (the cut ended within the transient, at "
                     f"{w0:.3g} µm of travel)")
    else:
        lines.append(f"  quasi-static: {_yes(s.get('quasi_static'))}: KE/IE max {num('ke_over_ie'):.2g} "
                     f"(limit {KE_IE_MAX:g}; mean {num('ke_over_ie_mean'):.2g}{above}), viscous ratio "
                     f"{vr_txt} (limit {VISCOUS_MAX:g})")
    if s.get("surface_measured"):
        lines.append(f"  bouncing back {num('bouncing_back_um'):.2f} µm (mean "
                     f"{num('bouncing_back_mean_um'):.2f} ± {num('bouncing_back_std_um'):.2f} over "
                     f"{int(s.get('surface_frames_measured', 0))} frames), actual depth of cut "
                     f"{num('actual_depth_of_cut_um'):.2f} µm; recovery converged: "
                     f"{_yes(s.get('recovery_converged'))}"
                     + (f" (fitted change over the last 10 µm {num('recovery_drift_um'):+.2f} ± "
                        f"{num('recovery_drift_se_um'):.2f} µm)" if math.isfinite(num("recovery_drift_se_um")) else "")
                     + (f"; the surface material started {num('surface_origin_mean_um'):.2f} µm above the "
                        "cutting plane" if math.isfinite(num("surface_origin_mean_um")) else ""))
    else:
        lines.append("  bouncing back: not measured (no frame had its measuring window on machined material)")
    # the damage left out of the depth, where it is the deeper (NaN compares False: no clause)
    apart = "".join(f"; {num(k):.1f} µm {where}, not counted" for k, where in (
        ("damage_depth_entry_um", "where the tool entered"),
        ("damage_depth_far_end_um", "at the fixed far end")) if num(k) > num("damage_depth_um"))
    lines.append(f"  damage depth {num('damage_depth_um'):.1f} µm below the cutting plane "
                 f"({s.get('damage_depth_kind', 'damaged material')}{apart})")
    if "debond_longest_um" in s:
        lines.append(f"  elements deleted down to {num('failed_element_depth_um'):.1f} µm below the cutting plane; "
                     f"debonds down to {num('debond_depth_um'):.1f} µm, the longest {num('debond_longest_um'):.1f} "
                     f"µm along one interface ({num('debonded_length_um'):.0f} µm in all)"
                     + (f"; by the interface law alone (no bulk neighbour deleted) the longest "
                        f"{num('debond_by_law_longest_um'):.1f} µm" if "debond_by_law_longest_um" in s else ""))
    if s.get("n_collapsed_particles", 0) > 0:
        lines.append(f"note: {s['n_collapsed_particles']} particle(s) compressed below "
                     f"{COLLAPSED_VOLUME_RATIO:g} of their volume (smallest V/V0 {num('min_volume_ratio'):.2g}; "
                     f"{s.get('bad_material_points', 0)} particle-steps inverted, with zero stress): crushed "
                     f"particles carry almost no force (docs/sph.md \"Collapsed particles\")")
    if "damage_note" in s:
        lines.append(f"note: {s['damage_note']}")
    return lines


@app.command()
def init(
    method: Annotated[str, typer.Option("--method", help="sph or fem.")] = "sph",
    orientation: Annotated[float, typer.Option("--orientation", help="Fibre orientation θ, "
                                                "degrees in [0, 180).")] = 0.0,
    dimension: Annotated[int, typer.Option("--dimension", help="2 or 3.")] = 2,
) -> None:
    """Print a commented case template (every field at the paper's default).

    Example: cfrpcut init --method fem --orientation 135 > case.yaml
    """
    from cfrpcut.config.template import template_yaml

    if method not in ("sph", "fem"):
        fail(f"--method = {method!r}: must be one of 'sph', 'fem'")
    if not (math.isfinite(orientation) and 0.0 <= orientation < 180.0):
        fail(f"--orientation = {orientation:g}: must be >= 0 and < 180 (degrees)")
    if dimension not in (2, 3):
        fail(f"--dimension = {dimension}: must be 2 or 3")
    try:
        text = template_yaml(method=method, orientation_deg=orientation, dimension=dimension)
    except Exception as e:  # a default that does not validate (e.g. 3D at 1 µm)
        from pydantic import ValidationError

        from cfrpcut.config import format_validation_error
        if isinstance(e, ValidationError):
            fail(f"the defaults do not validate for these options: {format_validation_error(e)}")
        raise
    typer.echo(text, nl=False)


@app.command()
def schema() -> None:
    """Print the JSON schema of a case file.

    Example: cfrpcut schema > case.schema.json
    """
    typer.echo(json.dumps(Case.model_json_schema(), indent=2, ensure_ascii=False))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


@app.command()
def info(
    result: Annotated[Path, typer.Argument(help="Result file (.h5) written by cfrpcut run.")],
) -> None:
    """Print a summary table of a result file; a damaged file gives one line and exit 2.

    Example: cfrpcut info results/quickstart.h5
    """
    from cfrpcut.results import hdf5

    try:
        res = hdf5.check_result(result)  # every frame read too: their checksums verified
    except hdf5.ResultFileError as e:
        fail(str(e))
        return
    _print_result(result, res)


def _get(obj, name, default=None):
    if isinstance(obj, dict):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _print_result(path: Path, res) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=str(path), show_header=True, header_style="bold")
    table.add_column("group")
    table.add_column("item")
    table.add_column("value", overflow="fold")
    cfg = _get(res, "config_yaml") or _get(res, "config")
    if isinstance(cfg, str):
        try:
            from cfrpcut.config import load_case_text
            case = load_case_text(cfg, source=f"{path}:/config")
            table.add_row("config", "case", case.name)
            table.add_row("config", "method", f"{case.method.kind} {case.dimension}D")
            table.add_row("config", "fibre_orientation_deg", _fmt(case.workpiece.fibre_orientation_deg))
            table.add_row("config", "cut.length_um", _fmt(case.cut.length_um))
        except ConfigError as e:
            table.add_row("config", "(not valid for this version)", str(e))
    for group in ("provenance", "scene_attrs", "summary"):
        d = _get(res, group) or {}
        for k, v in (d.items() if isinstance(d, dict) else []):
            table.add_row(group, str(k), _fmt(v))
    for group in ("scene", "history"):
        d = _get(res, group) or {}
        for k, v in (d.items() if isinstance(d, dict) else []):
            shape = getattr(v, "shape", None)
            table.add_row(group, str(k), f"array {tuple(shape)}" if shape is not None else _fmt(v))
    frames = _get(res, "frames")
    if frames:
        table.add_row("frames", "count", str(len(frames)))
    Console(width=120).print(table)



# commands that live with their layer
from cfrpcut.campaign.cli import campaign  # noqa: E402
from cfrpcut.report.cli import report  # noqa: E402

app.command("campaign")(campaign)
app.command("report")(report)


# An interrupt during the scene build or the JIT compile can leave half-built LLVM objects
# whose finalizers crash the interpreter at shutdown: CI once saw exit -11 instead of 130
# after the one-line message (test_resume.test_sigint_while_the_kernels_compile_exits_130_in_one_line).
# `run` sets this then, and the executable exits without finalizers; the run's own handlers
# have closed and removed what it wrote by that point.
_SKIP_FINALIZERS = False


def console_main(argv: list[str] | None = None) -> None:
    """The `cfrpcut` executable: `app`, with Click's usage errors (a missing argument, an
    unknown option or command, a value of the wrong type) as one line `error: ...` and exit 2,
    like every other user error, instead of Click's framed box. Bare `cfrpcut` prints the help."""
    import sys

    args = sys.argv[1:] if argv is None else list(argv)
    try:
        code = app(args=args or ["--help"], prog_name="cfrpcut", standalone_mode=False)
    except typer.TyperException as e:  # Click's errors (Typer vendors Click)
        ctx = getattr(e, "ctx", None)
        hint = f" (see '{ctx.command_path} -h')" if ctx is not None else ""
        typer.echo(f"error: {' '.join(e.format_message().split())}{hint}", err=True)
        raise SystemExit(e.exit_code) from None
    except typer.Abort:
        raise SystemExit(1) from None
    # standalone_mode=False returns a typer.Exit's code, or the command's value (None)
    code = code if isinstance(code, int) else 0
    if _SKIP_FINALIZERS:
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    raise SystemExit(code)


if __name__ == "__main__":  # pragma: no cover
    console_main()
