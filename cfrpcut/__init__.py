"""cfrpcut: micro-scale orthogonal cutting of UD-CFRP with SPH and FEM."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("cfrpcut")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"


def _drop_stale_numba_caches() -> None:
    """Numba's cache checks only the file of the cached function itself: a cached block loop
    keeps the old code of the kernels it inlines from other files (engine, materials, SPH
    passes) after they change — stale results, once a segfault. When the source of any module
    of the package that uses Numba changes, delete the package's cached Numba files (rebuilt
    on first use). Off with a custom NUMBA_CACHE_DIR; silent on read-only installs."""
    import hashlib
    import os
    import pathlib

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = pathlib.Path(__file__).resolve().parent
    try:
        h = hashlib.sha256()
        for f in sorted(here.rglob("*.py")):
            src = f.read_bytes()
            if b"numba" in src:
                h.update(f.relative_to(here).as_posix().encode() + b"\0" + src)
        digest = h.hexdigest()
        stamp = here / "__pycache__" / "numba-sources.sha256"
        if stamp.exists() and stamp.read_text() == digest:
            return
        for f in here.rglob("__pycache__/*.nb[ic]"):
            f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass


_drop_stale_numba_caches()
