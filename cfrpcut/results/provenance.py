"""Provenance of a result: what code, on which machine, when (stored as `/provenance` attributes).

The git revision is read from the `.git` directory above the package (HEAD, loose ref or
packed-refs) without running git, so it works where git is not installed and never fails:
outside a git tree it is the empty string.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import socket
import sys
from pathlib import Path


def utc_now_iso() -> str:
    """Current UTC time, ISO 8601 with seconds and a 'Z' suffix."""
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _find_git_dir(start: Path) -> Path | None:
    for d in (start, *start.parents):
        g = d / ".git"
        if g.is_dir():
            return g
        if g.is_file():  # worktree or submodule: "gitdir: PATH"
            try:
                text = g.read_text().strip()
            except OSError:
                return None
            if text.startswith("gitdir:"):
                p = Path(text[len("gitdir:"):].strip())
                return p if p.is_absolute() else (d / p).resolve()
    return None


def git_revision(start: str | Path | None = None) -> str:
    """Commit hash of the checkout holding `start` (default: this package), or '' if none."""
    try:
        start = Path(start) if start is not None else Path(__file__).resolve().parent
        gdir = _find_git_dir(start.resolve())
        if gdir is None:
            return ""
        head = (gdir / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head  # detached HEAD
        ref = head[len("ref:"):].strip()
        for base in (gdir, _common_dir(gdir)):
            loose = base / ref
            if loose.is_file():
                return loose.read_text().strip()
            packed = base / "packed-refs"
            if packed.is_file():
                for line in packed.read_text().splitlines():
                    parts = line.split()
                    if len(parts) == 2 and parts[1] == ref:
                        return parts[0]
        return ""
    except (OSError, UnicodeDecodeError):
        return ""


def _common_dir(gdir: Path) -> Path:
    c = gdir / "commondir"
    if c.is_file():
        try:
            p = Path(c.read_text().strip())
            return p if p.is_absolute() else (gdir / p).resolve()
        except OSError:
            pass
    return gdir


def _version_of(module_name: str) -> str:
    try:
        mod = __import__(module_name)
    except ImportError:
        return ""
    return str(getattr(mod, "__version__", ""))


def collect(**extra) -> dict:
    """Provenance of this process: package and library versions, git revision, host, time.

    Keyword arguments are added (or override); values should be str, int, float or bool.

    >>> p = collect(case="demo")
    >>> p["package"], p["case"]
    ('cfrpcut', 'demo')
    """
    import h5py
    import numpy

    from cfrpcut import __version__

    d = {
        "package": "cfrpcut",
        "package_version": __version__,
        "git_revision": git_revision(),
        "python_version": platform.python_version(),
        "numpy_version": numpy.__version__,
        "numba_version": _version_of("numba"),
        "h5py_version": h5py.version.version,
        "hdf5_version": h5py.version.hdf5_version,
        "pydantic_version": _version_of("pydantic"),
        "platform": platform.platform(),
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "command": " ".join(sys.argv),
        "created_utc": utc_now_iso(),
    }
    d.update(extra)
    return d
