"""Throughput of the shared engine (integrator + tool contact + BCs + history), node-steps/s.

A grid of nodes (default 250 x 200 = 50 000, 1 µm spacing, fibre mass, 2D per unit width)
held by per-node anchor springs (a trivial, parallel contributor, so the figure is the
engine's), the paper's tool (r = 5 µm, rake 25°, clearance 10°) pressing into its top
with friction (it starts 0.5 µm deep), every node evaluated for contact every step. JIT warm-up excluded; 1 and 2
threads; the chunked parallel path from `--par-min` nodes on.

    NUMBA_NUM_THREADS=2 python benchmarks/bench_engine.py [--nx 250 --ny 200 --steps 400]
"""

import argparse
import math
import time

import numba
import numpy as np
from numba import njit, prange

from cfrpcut.engine import EngineConfig, make_state, run
from cfrpcut.engine.kernels import begin_step, finish_step, should_stop, start_finish, start_prepare
from cfrpcut.engine.layout import I_STARTED, I_STEP, O_DT, S_DT, S_TIME
from cfrpcut.materials.data import FIBRE, FIBRE_DENSITY_KG_PER_M3
from cfrpcut.scene.tool import tool_geometry


@njit(cache=True, parallel=True)
def anchor_rhs(x, v, f, active, step, t, dt, out, data):
    """f -= k (x - x0) per node, in parallel (each node its own), and the nodal stable step."""
    k, x0, dtc = data
    for i in prange(x.shape[0]):
        f[i, 0] -= k[0] * (x[i, 0] - x0[i, 0])
        f[i, 1] -= k[0] * (x[i, 1] - x0[i, 1])
    if dtc[0] < out[O_DT]:
        out[O_DT] = dtc[0]


@njit(cache=True)
def bench_block(E, data, n_steps, hist):
    x, v, f, active, sc, isc, out = E[0], E[1], E[2], E[6], E[22], E[23], E[24]
    if isc[I_STARTED] == 0:
        start_prepare(E)
        anchor_rhs(x, v, f, active, isc[I_STEP], sc[S_TIME], sc[S_DT], out, data)
        start_finish(E, hist)
    done = 0
    while done < n_steps and not should_stop(E):
        begin_step(E)
        anchor_rhs(x, v, f, active, isc[I_STEP], sc[S_TIME], sc[S_DT], out, data)
        finish_step(E, hist)
        done += 1
    return done


def build(nx, ny, par_min):
    s = 1e-6
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))
    x = np.column_stack([s * ix.ravel(), s * iy.ravel()])
    n = x.shape[0]
    m = np.full(n, FIBRE_DENSITY_KG_PER_M3 * s * s)
    c = math.sqrt(FIBRE["E1_GPa"] * 1e9 / FIBRE_DENSITY_KG_PER_M3)
    dt_crit = 0.5 * s / c
    k = 2.0 * m[0] / dt_crit**2 / 4.0  # anchors well inside their own stability limit
    top = (ny - 1) * s
    geom = tool_geometry(5e-6, 25.0, 10.0, 30e-6, 30e-6)
    cfg = EngineConfig(mass_scale=100.0, speed_scale=600.0, friction_mu=0.3,
                       pen_limit_m=20 * s, history_every=100, health_every=0,
                       parallel_min_nodes=par_min)
    method = dict(k=np.array([k]), x0=x.copy(), dtc=np.array([dt_crit]))
    st = make_state(x, m, geom, (10e-6, top + 0.5 * s - 0.5e-6), cfg,
                    offset=np.full(n, 0.5 * s), method=method)
    return st


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--nx", type=int, default=250)
    ap.add_argument("--ny", type=int, default=200)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--par-min", type=int, default=8192)
    a = ap.parse_args()
    print(f"numba {numba.__version__}, NUMBA_NUM_THREADS={numba.config.NUMBA_NUM_THREADS}")
    for threads in (1, 2):
        if threads > numba.config.NUMBA_NUM_THREADS:
            continue
        numba.set_num_threads(threads)
        st = build(a.nx, a.ny, a.par_min)
        blk = bench_block
        run(st, blk, n_steps=20, block_steps=20)       # warm-up (JIT / cache load)
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            run(st, blk, n_steps=a.steps, block_steps=a.steps)
            best = min(best, time.perf_counter() - t0)
        n = st.n_nodes
        nc = int(st.history_array()[-1, -1])
        print(f"nodes {n:7d}  threads {threads}  steps {a.steps}  contact nodes {nc:4d}  "
              f"{a.steps / best:9.1f} steps/s  {n * a.steps / best / 1e6:7.2f} M node-steps/s")


if __name__ == "__main__":
    main()
