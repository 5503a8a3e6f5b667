"""The campaign directory on disk.

```
OUT/
  campaign.yaml            the campaign file as given
  campaign.origin          the absolute path it was read from (a relative base: is read there)
  cases.csv                one row per case: alias, hash, swept values, state, times, summary
  .lock                    held (flock) while a campaign process drives this directory
  <alias>-<hash12>/
    config.yaml            the resolved, validated case (every field; runtime.threads set)
    <alias>.h5             the result (written atomically by the runner)
    log.txt                what the case printed, and the traceback of a failure
    status.json            state pending | running | done | failed, error, times, host
```

A case is complete iff its status says `done`, its hash matches and its result file exists
with the size recorded at completion. Anything else (`running` left by a killed process,
`failed`, a missing or truncated result) is run again. Every file is written atomically
(temporary name in the same directory, fsync, rename).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator

from cfrpcut.campaign.naming import safe_child

__all__ = ["STATES", "atomic_write_text", "read_status", "write_status", "case_dir",
           "is_complete", "campaign_lock", "CampaignLocked", "now_iso", "report_progress"]

STATES = ("pending", "running", "done", "failed")
STATUS = "status.json"
CONFIG = "config.yaml"
ORIGIN = "campaign.origin"
LOG = "log.txt"


class CampaignLocked(RuntimeError):
    """Another campaign process drives the same directory."""


def now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime())


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write `text` to `path` so a reader sees the old or the new file, never a partial one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def case_dir(root: str | Path, dir_name: str) -> Path:
    """The case's directory, guaranteed to be a direct child of the campaign directory."""
    return safe_child(root, dir_name)


def read_status(d: str | Path) -> dict[str, Any]:
    """The case's status, or {'state': 'pending'} when there is none (or it is unreadable)."""
    p = Path(d) / STATUS
    try:
        s = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {"state": "pending"}
    if not isinstance(s, dict) or s.get("state") not in STATES:
        return {"state": "pending"}
    if any(s.get(k) is not None and not isinstance(s[k], str) for k in _TEXT_FIELDS):
        return {"state": "pending"}  # not what write_status wrote: as unreadable
    return s


# status fields (besides state, checked above) that are text or absent in every status
# write_status writes
_TEXT_FIELDS = ("hash", "alias", "result", "error", "host")


def write_status(d: str | Path, **fields: Any) -> dict[str, Any]:
    assert fields.get("state") in STATES, fields.get("state")
    atomic_write_text(Path(d) / STATUS, json.dumps(fields, indent=1, sort_keys=True) + "\n")
    return fields


def report_progress(d: str | Path, fraction: float, **info: Any) -> None:
    """For a solver running inside a campaign: record how far the case is (0..1, plus any
    JSON values such as step or simulated time) in its status, shown by the progress display.
    Does nothing outside a campaign (no status, or not 'running'). Call it at most every few
    seconds (one small atomic file write)."""
    s = read_status(d)
    if s.get("state") != "running":
        return
    s.update(info, progress=max(0.0, min(1.0, float(fraction))), progress_time=time.time())
    write_status(d, **s)


def is_complete(d: str | Path, digest: str) -> bool:
    s = read_status(d)
    if s.get("state") != "done" or s.get("hash") != digest or not s.get("result"):
        return False
    r = Path(d) / s["result"]
    try:
        return r.is_file() and r.stat().st_size == s.get("result_bytes")
    except OSError:
        return False


@contextlib.contextmanager
def campaign_lock(root: str | Path) -> Iterator[None]:
    """Exclusive lock on the campaign directory for the driving process (released on exit,
    also when the process is killed: the kernel drops flock locks with the descriptor)."""
    from cfrpcut.locks import exclusive

    p = Path(root) / ".lock"
    with exclusive(p, f"{root}: another campaign process is running in this directory "
                      f"(lock {p})", CampaignLocked):
        yield
