"""Python orchestration: blocks of steps bounded by wall time, health checks, history.

`run(state, block, ...)` calls the method's jitted block loop `block(E, data, n_steps, hist)`
(written from the kernels of `engine.kernels`, see `springs.run_block`) repeatedly. The block
size is chosen from the measured step rate so that a block takes about `block_wall_s`
(≤ 2 s), or fixed with `block_steps`; neither changes the arithmetic (stop tests, history
samples and dt updates are by step number inside the kernels). After each block a health
check (no fastmath) runs; on failure the state is put back to the last good block start and
`HealthError` is raised with a one-line diagnosis.
"""

from __future__ import annotations

import time as _time

import numpy as np

from cfrpcut.engine import layout as L
from cfrpcut.engine.kernels import health_check
from cfrpcut.engine.state import EngineState


_RUNTIME_READY = False


def ensure_parallel_runtime() -> None:
    """Start Numba's thread pool before any cached block loop runs.

    A non-parallel function loaded from Numba's cache that calls `parallel=True` kernels
    (every block loop: the engine's chunked passes) segfaults when no parallel function has
    been compiled or called in the process yet: the threading layer is launched on the compile
    path, not on the cache-load path (numba 0.68.1; reproduced here, fixed by this call).
    `run` calls it; call it yourself before calling a block loop directly."""
    global _RUNTIME_READY
    if _RUNTIME_READY:
        return
    try:
        from numba.np.ufunc.parallel import _launch_threads
        _launch_threads()
    except ImportError:  # layout of a future Numba: a parallel call does the same
        _warm_parallel()
    _RUNTIME_READY = True


def _warm_parallel():
    import numba

    @numba.njit(parallel=True)
    def _touch(a):
        for i in numba.prange(a.shape[0]):
            a[i] += 1.0

    _touch(np.zeros(4))


class HealthError(RuntimeError):
    """A failed health check. `.diagnosis` (one line), `.code`, `.node`, `.step`,
    `.bad_state` (the state where it was found), the run's state is the last good one."""

    def __init__(self, diagnosis, code, node, step, bad_state):
        super().__init__(diagnosis)
        self.diagnosis = diagnosis
        self.code = code
        self.node = node
        self.step = step
        self.bad_state = bad_state


def diagnose(state: EngineState, code: int, node: int, step: int, last_good_step: int) -> str:
    """The one-line diagnosis: step, time, node id, position, which check."""
    what = L.HEALTH_NAMES.get(code, f"code {code}")
    if node >= 0:
        nid = int(state.node_id[node])
        pos = ", ".join(f"{c:.6e}" for c in state.x[node])
        extra = ""
        if code == L.H_PENETRATION or code == L.H_EHM:
            extra = f", penetration {state.pen[node]:.3e} m"
        if code == L.H_VELOCITY:
            extra = f", speed {np.linalg.norm(state.v[node]):.3e} m/s"
        where = f"node {nid} at ({pos}) m{extra}"
    else:
        where = f"dt = {state.dt:.3e} s"
    return (f"health check failed at step {step} (t = {state.time:.6e} s): {what}: {where}; "
            f"state reset to the last good step {last_good_step}")


def run(state: EngineState, block, *, n_steps: int | None = None, t_end: float | None = None,
        block_steps: int | None = None, block_wall_s: float = 2.0, first_block_steps: int = 16,
        checkpoint_path=None, on_block=None) -> EngineState:
    """Advance `state` in place by `n_steps` steps (from its current step) and/or to `t_end`.

    block: the method's jitted block loop `block(E, data, n_steps, hist) -> steps done`.
    block_steps: fixed steps per block; otherwise sized from the measured rate to take about
    `block_wall_s` seconds (at most 2 s). on_block(state) is called after every healthy block
    (output, progress bar, signals). checkpoint_path: where the last good state is written
    when a health check fails. Returns the state.
    """
    ensure_parallel_runtime()
    if block_wall_s > 2.0:
        raise ValueError(f"block_wall_s = {block_wall_s}: must be <= 2 s (responsiveness)")
    if n_steps is None and t_end is None:
        raise ValueError("give n_steps or t_end")
    step_end = state.step + n_steps if n_steps is not None else np.iinfo(np.int64).max
    state.isc[L.I_STEP_END] = step_end
    state.sc[L.S_T_END] = np.inf if t_end is None else float(t_end)
    every = int(state.isc[L.I_HIST_EVERY])
    nb = int(block_steps) if block_steps else int(first_block_steps)
    E = state.engine_tuple()
    data = state.data()
    while True:
        if state.isc[L.I_STARTED] and (state.step >= step_end or state.time >= state.sc[L.S_T_END]):
            break
        good = state.copy()
        hist = np.zeros((nb // every + 2, L.NHIST))
        state.isc[L.I_HIST_N] = 0
        t0 = _time.perf_counter()
        done = block(E, data, nb, hist)
        wall = _time.perf_counter() - t0
        rows = int(state.isc[L.I_HIST_N])
        if rows:
            state.history.append(hist[:rows].copy())
        code = int(state.isc[L.I_FAIL])
        node = int(state.isc[L.I_FAIL_NODE])
        fstep = int(state.isc[L.I_FAIL_STEP])
        if code == L.H_OK:
            code, node = health_check(E)
            fstep = state.step
        if code != L.H_OK:
            bad = state.copy()
            msg = diagnose(bad, code, node, fstep, good.step)
            state.assign(good)
            if checkpoint_path is not None:
                state.save(checkpoint_path)
            raise HealthError(msg, code, node, fstep, bad)
        if on_block is not None:
            on_block(state)
        if done == 0:
            break
        if not block_steps:
            rate = done / max(wall, 1e-6)
            nb = int(min(max(1, 0.8 * block_wall_s * rate), 4 * nb + 16, 10_000_000))
    return state
