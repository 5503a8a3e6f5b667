"""`cfrpcut campaign`: register with ``app.command("campaign")(campaign)`` in cfrpcut/cli.py."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Annotated, Optional

import typer

from cfrpcut.config import ConfigError

EXIT_USER_ERROR = 2
EXIT_CASES_FAILED = 1


def _fail(message: str) -> None:
    typer.echo(f"error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def _dry_run_table(camp, out_dir: Path) -> None:
    from rich.console import Console
    from rich.table import Table

    from cfrpcut.campaign.run import case_states

    states = case_states(camp, out_dir) if out_dir.is_dir() else ["pending"] * len(camp.cases)
    paths = camp.swept_paths
    table = Table(title=f"campaign {camp.spec.name}: {len(camp.cases)} cases -> {out_dir}",
                  header_style="bold")
    table.add_column("#", justify="right")
    table.add_column("alias")
    table.add_column("hash")
    for p in paths:
        table.add_column(p)
    table.add_column("state")
    for c, s in zip(camp.cases, states):
        vals = []
        for p in paths:
            v = c.overrides.get(p, "")
            vals.append(f"{v:g}" if isinstance(v, float) else str(v))
        table.add_row(str(c.index), c.alias, c.digest[:12], *vals, s)
    Console(width=200, soft_wrap=True).print(table)
    n_done = sum(s == "done" for s in states)
    typer.echo(f"{len(camp.cases)} cases: {n_done} complete, {len(camp.cases) - n_done} to run "
               f"(dry run: nothing was run or written)")


def campaign(
    campaign_file: Annotated[Path, typer.Argument(metavar="CAMPAIGN.yaml",
                                                  help="Campaign file (YAML): a base case and a sweep.")],
    jobs: Annotated[Optional[int], typer.Option(
        "--jobs", "-j", min=1,
        help="Local worker processes (default: execution.jobs of the file, else all cores); "
             "Numba threads per worker = cores // jobs.")] = None,
    scheduler: Annotated[Optional[str], typer.Option(
        "--scheduler", metavar="ADDRESS",
        help="Run on a running Dask scheduler, e.g. tcp://10.0.0.1:8786 (needs the 'dask' "
             "extra and a file system shared with the workers).")] = None,
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="Validate every case and print the table of cases; run nothing.")] = False,
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="Campaign directory (default: results/<campaign name>).")] = None,
) -> None:
    """Run a sweep of cases, each in its own directory; reruns skip complete cases.

    Every case is validated before anything runs (one-line error naming the field, exit 2).
    A failing case is recorded (status.json, log.txt) and the others go on; exit 1 if any
    failed. Rerun the same command to retry failed or interrupted cases.

    Example: cfrpcut campaign campaigns/paper-2d.yaml --jobs 2 --out results/paper-2d
    """
    from cfrpcut.campaign.expand import load_campaign

    try:
        camp = load_campaign(campaign_file)
    except ConfigError as e:
        _fail(str(e))
        return
    out_dir = out if out is not None else Path("results") / camp.spec.name
    if dry_run:
        try:
            if out_dir.exists() and not out_dir.is_dir():
                _fail(f"{out_dir}: the campaign directory is a file")
            _dry_run_table(camp, out_dir)
        except OSError as e:
            _fail(f"{e.filename or out_dir}: {e.strerror or e}")
        return
    from cfrpcut.campaign.run import CampaignTerminated, run_campaign
    from cfrpcut.campaign.store import CampaignLocked
    from cfrpcut.checkpoint import EXIT_SIGINT, EXIT_SIGTERM

    try:
        outcome = run_campaign(camp, out_dir, jobs=jobs, scheduler=scheduler, echo=typer.echo)
    except (CampaignLocked, RuntimeError) as e:
        _fail(str(e))
        return
    except OSError as e:
        _fail(f"{e.filename or out_dir}: {e.strerror or e}")
        return
    except KeyboardInterrupt as e:
        again = [("--out", out), ("--jobs", jobs), ("--scheduler", scheduler)]
        rerun = shlex.join(["cfrpcut", "campaign", str(campaign_file)]
                           + [str(x) for opt, v in again if v is not None for x in (opt, v)])
        typer.echo(f"interrupted: the cases that were running are not done; rerun "
                   f"'{rerun}' to complete the missing ones", err=True)
        raise typer.Exit(EXIT_SIGTERM if isinstance(e, CampaignTerminated) else EXIT_SIGINT) \
            from None
    if not outcome.ok:
        raise typer.Exit(EXIT_CASES_FAILED)
