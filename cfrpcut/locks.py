"""Exclusive advisory locks on output directories (flock), for runs and campaigns.

The kernel drops a flock lock with its descriptor, so a killed process never leaves a
directory locked; a lock file left by one (it holds the holder's pid only) is reused.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def exclusive(path: str | Path, message: str, error: type[Exception], *,
              remove: bool = False) -> Iterator[None]:
    """Hold an exclusive lock on `path` (created if needed) for the block; raise
    error(message) at once if another process holds it. remove: delete the file at the end,
    while still holding the lock (so a directory is left as it would be without it)."""
    import fcntl

    fh = open(path, "a+")
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise error(message) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        try:
            yield
        finally:
            if remove:
                Path(path).unlink(missing_ok=True)
    finally:
        fh.close()
