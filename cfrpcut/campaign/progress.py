"""Progress display of a campaign: cases done / running / failed, and each running case.

On a terminal a rich live panel (refreshed from the cases' `status.json`, so it shows what
the workers report, also on Dask); elsewhere (a log, a test) one line per finished case.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from cfrpcut.campaign.store import read_status

__all__ = ["Progress"]


class Progress:
    def __init__(self, total: int, skipped: int, dirs: dict[str, Path], *, live: bool | None = None,
                 echo=print):
        self.total, self.skipped, self.dirs = total, skipped, dirs
        self.done = self.failed = 0
        self.finished: set[str] = set()
        self.echo = echo
        self._t0 = time.time()
        self._live = None
        if live is None:
            import sys
            live = sys.stdout.isatty()
        self.use_live = live

    # -- counts
    def running(self) -> dict[str, dict[str, Any]]:
        out = {}
        for alias, d in self.dirs.items():
            if alias in self.finished:
                continue
            s = read_status(d)
            if s.get("state") == "running":
                out[alias] = s
        return out

    def _counts(self) -> str:
        n_run = len(self.running()) if self.use_live else 0
        pending = len(self.dirs) - len(self.finished) - n_run
        return (f"{self.done + self.skipped}/{self.total} done ({self.skipped} before), "
                f"{n_run} running, {pending} pending, {self.failed} failed")

    def _render(self):
        from rich.console import Group
        from rich.table import Table
        from rich.text import Text

        table = Table(show_header=True, header_style="bold", box=None)
        table.add_column("running case")
        table.add_column("host")
        table.add_column("elapsed", justify="right")
        table.add_column("progress", justify="right")
        now = time.time()
        for alias, s in self.running().items():
            p = s.get("progress")
            started = s.get("started_epoch", None)
            el = f"{now - started:.0f} s" if started else ""
            table.add_row(alias, str(s.get("host", "")), el,
                          f"{100 * p:.0f} %" if isinstance(p, (int, float)) else "-")
        return Group(Text(f"campaign: {self._counts()}  ({now - self._t0:.0f} s)"), table)

    # -- lifecycle
    def __enter__(self) -> "Progress":
        if self.use_live:
            from rich.live import Live

            self._live = Live(self._render(), refresh_per_second=2, get_renderable=self._render)
            self._live.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self._live is not None:
            self._live.__exit__(*exc)
            self._live = None

    def case_finished(self, alias: str, status: dict[str, Any]) -> None:
        self.finished.add(alias)
        ok = status.get("state") == "done"
        if ok:
            self.done += 1
        else:
            self.failed += 1
        n = self.done + self.failed + self.skipped
        t = status.get("run_time_s")
        took = f" in {t:.3g} s" if isinstance(t, (int, float)) else ""
        line = (f"[{n}/{self.total}] done   {alias}{took}" if ok else
                f"[{n}/{self.total}] FAILED {alias}{took}: {status.get('error', '?')}")
        if self._live is not None:
            self._live.console.print(line)
        else:
            self.echo(line)
