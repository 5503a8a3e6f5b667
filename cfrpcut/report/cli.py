"""`cfrpcut report`: register with ``app.command("report")(report)`` in cfrpcut/cli.py."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

EXIT_USER_ERROR = 2


def _fail(message: str) -> None:
    typer.echo(f"error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def report(
    campaign_dir: Annotated[Path, typer.Argument(
        metavar="CAMPAIGN_DIR",
        help="Campaign directory written by 'cfrpcut campaign' (or a folder of result .h5 files).")],
    measured: Annotated[Optional[Path], typer.Option(
        "--measured", "-m", metavar="forces.csv",
        help="Measured forces, CSV with columns theta_deg, Fc, Ft, unit (N/mm, N/m or N), width_mm "
             "(needed for unit N); see docs/report.md.")] = None,
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="Report directory (default: CAMPAIGN_DIR/report).")] = None,
) -> None:
    """Tables, plots and report.md of a campaign's results.

    Forces per case, FEM vs SPH, the paper's claims, speed against error:
    forces.csv, forces.h5, comparison.csv, paper_claims.csv, speed_vs_error.csv,
    measured_error.csv (with --measured), resolution_order.csv (a sweep of three or
    more resolutions), cases_not_analysed.csv, plots/*.png.

    A broken result file is listed with its reason and skipped; failed or
    pending cases are listed. Exit 0 when the report was written, 2 on a user
    error (one line, nothing written).

    Example: cfrpcut report results/paper-2d --measured forces.csv --out rep
    """
    from cfrpcut.report.build import build_report
    from cfrpcut.report.tables import MeasuredError

    try:
        outcome = build_report(campaign_dir, measured=measured, out=out, echo=typer.echo)
    except (FileNotFoundError, NotADirectoryError, MeasuredError) as e:
        _fail(str(e))
        return
    except OSError as e:  # no permission, a full disk, a file size limit
        _fail(f"{e.filename or out}: {e.strerror or e} (no report written; an earlier one "
              f"is kept)")
        return
    for b in outcome.not_done:
        typer.echo(f"not analysed: {b['alias']} ({b['state']}{': ' + b['reason'] if b['reason'] else ''})")
    typer.echo(outcome.message)
    typer.echo(f"wrote {outcome.out_dir / 'report.md'}")
