"""Drive a campaign: prepare the case directories, run what is not complete, write the index.

```python
from cfrpcut.campaign import load_campaign, run_campaign, results_table
camp = load_campaign("campaigns/paper-2d.yaml")      # every case validated here
outcome = run_campaign(camp, "results/paper-2d", jobs=2)
print(outcome.message)                               # e.g. "8 cases: 8 done, 0 failed"
df = results_table("results/paper-2d")               # one row per case (pandas)
```

Rerunning skips complete cases (and says "nothing to do: N cases complete" when there is
nothing left), retries failed ones and any case left `running` by a killed process; a case
whose physics did not change keeps its directory (its name holds the physics hash) and is
never recomputed.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cfrpcut.campaign.expand import Campaign, resolved_yaml
from cfrpcut.campaign.executors import (DEFAULT_RUNNER, LocalExecutor, dask_executor,
                                        plan_threads)
from cfrpcut.campaign.progress import Progress
from cfrpcut.campaign.store import (CONFIG, ORIGIN, atomic_write_text, campaign_lock, case_dir,
                                    is_complete, read_status, write_status)

__all__ = ["Outcome", "run_campaign", "case_states", "results_table", "INDEX", "VOLATILE_COLUMNS"]

INDEX = "cases.csv"
#: columns that differ between two identical runs (where and when a case ran)
VOLATILE_COLUMNS = ("run_time_s", "host", "pid", "started", "finished", "attempts", "threads")


@dataclass
class Outcome:
    total: int
    skipped: int
    done: int = 0
    failed: list[str] = field(default_factory=list)
    message: str = ""

    @property
    def ok(self) -> bool:
        return not self.failed


def case_states(camp: Campaign, out_dir: str | Path) -> list[str]:
    """'done' (complete), or the recorded state (pending / running / failed) of every case."""
    out = []
    for c in camp.cases:
        d = Path(out_dir) / c.dir_name
        out.append("done" if is_complete(d, c.digest) else read_status(d).get("state", "pending"))
    return out


def _make_executor(camp: Campaign, jobs: int | None, scheduler: str | None):
    ex = camp.spec.execution
    if scheduler or ex.dask is not None:
        return dask_executor(scheduler, ex.dask, ex.threads_per_case)
    n, t = plan_threads(jobs or ex.jobs, ex.threads_per_case)
    return LocalExecutor(n, t)


def run_campaign(camp: Campaign, out_dir: str | Path, *, jobs: int | None = None,
                 scheduler: str | None = None, executor=None, runner: str = DEFAULT_RUNNER,
                 live: bool | None = None, echo=print) -> Outcome:
    """Run every case of `camp` that is not complete in `out_dir`; never raises for a failing
    case (it is recorded as failed). `executor` overrides the choice from jobs/scheduler/the
    campaign file (tests pass a DaskExecutor on a LocalCluster); `runner` is the
    'module:function(case, out_dir) -> Path' that computes one case."""
    root = Path(out_dir)
    fresh = not root.exists()
    root.mkdir(parents=True, exist_ok=True)
    with campaign_lock(root):
        atomic_write_text(root / "campaign.yaml", camp.text)
        if camp.source is not None:  # where a relative base: is read from
            atomic_write_text(root / ORIGIN, f"{Path(camp.source).resolve()}\n")
        todo, dirs = [], {}
        for c in camp.cases:
            d = case_dir(root, c.dir_name)
            if is_complete(d, c.digest):
                continue
            dirs[c.alias] = d
            todo.append(c)
        total = len(camp.cases)
        outcome = Outcome(total=total, skipped=total - len(todo))
        if not todo:
            _write_index(camp, root)
            outcome.message = f"nothing to do: {total} cases complete"
            echo(outcome.message)
            return outcome
        own = executor is None
        if own:
            try:
                executor = _make_executor(camp, jobs, scheduler)
            except BaseException:  # e.g. no scheduler at the address: leave no new directory
                if fresh:
                    shutil.rmtree(root, ignore_errors=True)
                raise
        try:
            tasks = []
            retry = 0
            for c in todo:
                d = dirs[c.alias]
                d.mkdir(exist_ok=True)
                prev = read_status(d)
                retry += prev.get("state") in ("failed", "running", "done")
                text = resolved_yaml(c.case, executor.threads)
                atomic_write_text(d / CONFIG, text)
                attempt = int(prev.get("attempts", 0) or 0) + 1
                write_status(d, state="pending", hash=c.digest, alias=c.alias, attempts=attempt - 1,
                             previous_error=prev.get("error"))
                tasks.append({"dir": str(d), "digest": c.digest, "alias": c.alias,
                              "config_yaml": text, "runner": runner, "attempt": attempt})
            echo(f"campaign {camp.spec.name}: {len(todo)} of {total} cases to run "
                 f"({outcome.skipped} complete, {retry} retried) on {executor.describe()}")
            with Progress(total, outcome.skipped, dirs, live=live, echo=echo) as prog:
                def on_done(task: dict[str, Any], status: dict[str, Any]) -> None:
                    prog.case_finished(task["alias"], status)
                    if status.get("state") == "done":
                        outcome.done += 1
                    else:
                        outcome.failed.append(task["alias"])
                with _sigterm_as_interrupt():
                    executor.run(tasks, on_done)
        finally:
            if own and hasattr(executor, "close"):
                executor.close()
        _write_index(camp, root)
        outcome.message = (f"{total} cases: {outcome.done + outcome.skipped} done "
                           f"({outcome.skipped} before this run), {len(outcome.failed)} failed")
        if outcome.failed:
            outcome.message += f" ({', '.join(outcome.failed)}; see their log.txt; rerun to retry)"
        echo(outcome.message)
        return outcome


class CampaignTerminated(KeyboardInterrupt):
    """SIGTERM of the campaign's driver; `cfrpcut campaign` exits 143 on it, as `run` does."""


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (a batch system's kill, `kill PID`) stops the campaign like Ctrl-C: the workers
    are stopped and their cases left not done, instead of orphaned workers running on."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise CampaignTerminated

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


# ------------------------------------------------------------------------------ tables
def _flat(value: Any) -> Any:
    if isinstance(value, (list, dict)):
        import json
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return value


def _result_columns(path: Path) -> dict[str, Any]:
    """Scalar /summary attributes of a result and a digest of its arrays (scene, history)."""
    import numpy as np

    from cfrpcut.results.hdf5 import ResultFileError, read_result

    try:
        r = read_result(path)
    except ResultFileError as e:
        return {"result_error": str(e)}
    cols: dict[str, Any] = {}
    for k, v in sorted((r.summary or {}).items()):
        if isinstance(v, (bool, int, float, str, np.generic)):
            cols[f"summary.{k}"] = v.item() if isinstance(v, np.generic) else v
    h = hashlib.sha256()
    for group in (r.scene or {}, r.history or {}):
        for k in sorted(group):
            a = np.ascontiguousarray(group[k])
            h.update(k.encode())
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
    cols["result_digest"] = h.hexdigest()[:16]
    return cols


def _rows(camp: Campaign, root: Path) -> list[dict[str, Any]]:
    paths = camp.swept_paths
    rows = []
    for c in camp.cases:
        d = root / c.dir_name
        s = read_status(d)
        state = "done" if is_complete(d, c.digest) else s.get("state", "pending")
        row: dict[str, Any] = {"alias": c.alias, "label": c.label, "hash": c.digest[:12],
                               "dir": c.dir_name}
        row.update({p: _flat(c.overrides.get(p)) for p in paths})
        row.update({"state": state, "error": s.get("error") if state == "failed" else None,
                    "result": s.get("result") if state == "done" else None})
        row.update({k: s.get(k) for k in VOLATILE_COLUMNS})
        if state == "done":
            row.update(_result_columns(d / s["result"]))
        rows.append(row)
    return rows


def _write_index(camp: Campaign, root: Path) -> None:
    rows = _rows(camp, root)
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    atomic_write_text(root / INDEX, buf.getvalue())


def results_table(out_dir: str | Path, camp: Campaign | None = None):
    """The campaign's table (pandas DataFrame), from `cases.csv` or rebuilt from `camp`."""
    import pandas as pd

    root = Path(out_dir)
    if camp is not None:
        return pd.DataFrame(_rows(camp, root))
    return pd.read_csv(root / INDEX)
