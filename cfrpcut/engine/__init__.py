"""The shared explicit engine: nodes, velocity-Verlet integration, time step, boundary
conditions, rigid-tool contact with Coulomb friction, energies, health checks, checkpoints.
See docs/engine.md for how a method (SPH, FEM) plugs in."""

import os

# Numba's default OpenMP threading layer spins its idle workers; on a shared or loaded machine
# they steal the cores the working threads need (measured: 2 threads 6x slower than 1 at
# load 7 on 2 cores; passive: equal). libgomp reads this when Numba first starts its pool, so
# set it before any parallel kernel runs; an explicit user setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "passive")



from cfrpcut.engine.driver import HealthError, ensure_parallel_runtime, run  # noqa: E402,F401
from cfrpcut.engine.state import EngineConfig, EngineState, make_state  # noqa: E402,F401
