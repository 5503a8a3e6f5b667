"""The shared explicit engine: nodes, velocity-Verlet integration, time step, boundary
conditions, rigid-tool contact with Coulomb friction, energies, health checks, checkpoints.
See docs/engine.md for how a method (SPH, FEM) plugs in."""

import os

# Numba's default OpenMP threading layer spins its idle workers; on a shared or loaded machine
# they steal the cores the working threads need (measured: 2 threads 6x slower than 1 at
# load 7 on 2 cores; passive: equal). libgomp reads this when Numba first starts its pool, so
# set it before any parallel kernel runs; an explicit user setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "passive")



def _drop_stale_numba_caches():
    """Numba's cache checks only the file of the cached function itself: a method's cached
    block loop keeps the old engine code after `engine/kernels.py` changes (stale results,
    and we once saw a segfault). When the engine kernels' sources change, delete the cached
    Numba files of the package (they are rebuilt on first use). Off with a custom
    NUMBA_CACHE_DIR; silent on read-only installs."""
    import hashlib
    import pathlib

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = pathlib.Path(__file__).resolve().parent
    try:
        src = b"".join((here / n).read_bytes() for n in ("kernels.py", "layout.py", "tool_sdf.py"))
        digest = hashlib.sha256(src).hexdigest()
        stamp = here / "__pycache__" / "engine-kernels.sha256"
        if stamp.exists() and stamp.read_text() == digest:
            return
        for f in here.parent.rglob("__pycache__/*.nb[ic]"):
            f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass


_drop_stale_numba_caches()

from cfrpcut.engine.driver import HealthError, ensure_parallel_runtime, run  # noqa: E402,F401
from cfrpcut.engine.state import EngineConfig, EngineState, make_state  # noqa: E402,F401
