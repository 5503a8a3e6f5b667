"""Throughput of the FULL FEM step on the engine: element-cycles per second, 1 and 2 threads.

One cycle = one step of `fem.step.run_block` on the shared engine for one element: the whole
`fem_rhs` (tie, F, the shared matrix J2 kernel in FEM mode with its failure flag, deletion
check, stress forces, Flanagan–Belytschko stiffness hourglass with its energy, Abaqus bulk
viscosity, per-force-kind work sums, stable step) plus the engine's begin/finish (tool
contact pass, reactions, kicks and drift, history every 100 steps). Problem: a matrix-only
plane-strain block of nx × ny square quads (default 500 × 100 = 50 000 quads, 1 µm), the
case defaults for hourglass (stiffness) and bulk viscosity, built by
`tests/test_fem_verification.matrix_block_model` (the FEM method's own `method_arrays`),
free boundaries, an isochoric stretching velocity field (vx = ε̇x, vy = −ε̇y about the
centre) large enough that J2 yields in the interior within the run; the yielded and deleted
fractions are printed. The tool is parked 1 mm away (its contact pass still runs over every
node). JIT warm-up (and Numba's cache load) excluded: each thread count first runs 10 steps.

    NUMBA_NUM_THREADS=2 python benchmarks/bench_fem_step.py [--nx 500 --ny 100 --steps 300 --repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# as cfrpcut.engine does: idle OpenMP workers sleep instead of spinning (shared cores)
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import numba  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_fem_verification import matrix_block_model  # noqa: E402

from cfrpcut.engine.driver import run  # noqa: E402
from cfrpcut.fem import step as S  # noqa: E402


def make(nx, ny, rate):
    n = (nx + 1) * (ny + 1)
    xs = np.linspace(0.0, nx * 1e-6, nx + 1)
    ys = np.linspace(-ny * 1e-6, 0.0, ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    v0 = np.stack([rate * (X.ravel() - 0.5 * xs[-1]), -rate * (Y.ravel() - 0.5 * ys[0])], axis=1)
    st, _, _ = matrix_block_model(nx * 1.0, ny * 1.0, nx, ny, v0=v0)
    assert st.n_nodes == n
    return st


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--nx", type=int, default=500)
    ap.add_argument("--ny", type=int, default=100)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rate", type=float, default=2e6, help="stretching rate 1/s")
    args = ap.parse_args()
    m = args.nx * args.ny
    load = os.getloadavg()[0]
    print(f"FEM full step (fem.step.run_block on the engine): {m} quads, "
          f"{(args.nx + 1) * (args.ny + 1)} nodes ({args.nx} x {args.ny}, 1 um, matrix J2, stiffness "
          f"hourglass, bulk viscosity), {args.steps} steps x best of {args.repeat}; numba "
          f"{numba.__version__}, OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}, max threads "
          f"{numba.config.NUMBA_NUM_THREADS}, {os.cpu_count()} cpus, load average {load:.1f}")
    hist = {}
    for nt in (1, 2):
        if nt > numba.config.NUMBA_NUM_THREADS:
            print(f"  threads={nt}: skipped (NUMBA_NUM_THREADS={numba.config.NUMBA_NUM_THREADS})")
            continue
        numba.set_num_threads(nt)
        best = np.inf
        for _ in range(args.repeat):
            st = make(args.nx, args.ny, args.rate)
            run(st, S.run_block, n_steps=10, block_steps=10)          # warm-up, JIT/cache load
            t0 = time.perf_counter()
            run(st, S.run_block, n_steps=args.steps, block_steps=args.steps)
            best = min(best, time.perf_counter() - t0)
        d = st.method
        hist[nt] = st.history_array()
        print(f"  threads={nt}: {best / args.steps * 1e3:8.3f} ms/step  "
              f"{m * args.steps / best:.3e} element-cycles/s  (yielded "
              f"{np.mean(d['mstate'][:, 0] > 0):.0%}, deleted {np.mean(d['alive'] <= 0):.1%}, "
              f"dt {st.dt:.3g} s)")
    if len(hist) == 2:
        print(f"  1 vs 2 threads bit-identical histories: {np.array_equal(hist[1], hist[2])}")


if __name__ == "__main__":
    main()
