"""Throughput of the FEM element kernel: element-cycles per second, 1 and 2 threads.

One cycle = deformation gradient at the centre (fem.quad.deformation_gradient), the stress
update per element — ``--stress j2``: the shared matrix kernel
(materials.matrix.matrix_update_plane, J2 + hardening table, FEM mode, large-deformation
unrotated frame); ``--stress elastic``: plane-strain linear elasticity on the small strain,
written here — internal force + Flanagan–Belytschko stiffness hourglass
(fem.quad.element_forces), the race-free gather per node, and a central-difference node
update. JIT warm-up is excluded. The nodes start with a uniform stretching velocity field
(free boundaries), so the J2 model yields wherever the unloading waves from the boundary
have not yet arrived; the fraction that yielded is printed.

    NUMBA_NUM_THREADS=2 python benchmarks/bench_fem.py [--stress j2|elastic] [--elements 50000] [--steps 200]
"""

from __future__ import annotations

import argparse
import math
import os
import time

# as cfrpcut.engine does: idle OpenMP workers sleep instead of spinning (shared cores)
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import numba  # noqa: E402
import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

from cfrpcut.fem import mesh as fm, quad  # noqa: E402
from cfrpcut.materials import data  # noqa: E402
from cfrpcut.materials.matrix import matrix_update_plane  # noqa: E402
from cfrpcut.materials.props import matrix_props  # noqa: E402


@njit(cache=True, parallel=True)
def elastic_stress(F, lam, mu, stress):
    for e in prange(F.shape[0]):
        exx = F[e, 0, 0] - 1.0
        eyy = F[e, 1, 1] - 1.0
        exy = 0.5 * (F[e, 0, 1] + F[e, 1, 0])
        tr = exx + eyy
        stress[e, 0] = lam * tr + 2 * mu * exx
        stress[e, 1] = lam * tr + 2 * mu * eyy
        stress[e, 2] = lam * tr
        stress[e, 3] = 2 * mu * exy


@njit(cache=True)
def _j2_point(F_old, F, shat, state, props, stress):
    # a plain call: the parfor pass of the prange loop does not see the inlined kernel
    return matrix_update_plane(F_old, F, shat, state, props, stress)


@njit(cache=True, parallel=True)
def j2_stress(F_old, F, shat, state, props, stress):
    """The shared matrix kernel per element; F_old ← F afterwards."""
    for e in prange(F.shape[0]):
        _j2_point(F_old[e], F[e], shat[e], state[e], props, stress[e])
        for i in range(2):
            for j in range(2):
                F_old[e, i, j] = F[e, i, j]


@njit(cache=True, parallel=True)
def central_difference(x, v, f, inv_mass, dt):
    for i in prange(x.shape[0]):
        v[i, 0] -= dt * f[i, 0] * inv_mass[i]
        v[i, 1] -= dt * f[i, 1] * inv_mass[i]
        x[i, 0] += dt * v[i, 0]
        x[i, 1] += dt * v[i, 1]


def run(model, x, v, inv_mass, dt, steps, lam, mu, bufs, j2):
    F, s, f, F_old, shat, state, props = bufs
    for _ in range(steps):
        quad.deformation_gradient(x, model.quads, model.b0, F)
        if j2:
            j2_stress(F_old, F, shat, state, props, s)
        else:
            elastic_stress(F, lam, mu, s)
        quad.element_forces(x, v, model.quads, s, model.gamma0, model.k_hg, model.c_hgv,
                            model.alive, model.fe, model.e_hg, model.p_hgv)
        quad.gather_nodal_forces(model.fe, model.ptr, model.inc_elem, model.inc_corner, f)
        central_difference(x, v, f, inv_mass, dt)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--elements", type=int, default=50_000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--theta", type=float, default=45.0)
    ap.add_argument("--stress", choices=("j2", "elastic"), default="j2")
    args = ap.parse_args()
    side = math.sqrt(args.elements * 1.25)
    mesh = fm.micro_zone_mesh(args.theta, side, args.elements / side, 1.0, 0.3)
    X = mesh.nodes_m
    m = mesh.n_elements
    E, nu, rho = data.MATRIX["E_GPa"] * 1e9, data.MATRIX["nu"], data.MATRIX_DENSITY_KG_PER_M3
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    model = quad.QuadModel(X, mesh.quads, np.full(m, mu), kappa_stiffness=0.1)
    mass = quad.lumped_mass(model.area0, np.full(m, rho), model.quads, len(X))
    L = np.empty(m)
    quad.characteristic_length(X, model.quads, L)
    dt = 0.9 * L.min() / math.sqrt((lam + 2 * mu) / rho)
    rng = np.random.default_rng(0)
    x0 = X + 1e-9 * rng.standard_normal(X.shape)
    # a uniform stretch rate: ~3 % strain over the run where no unloading wave has arrived
    W = np.array([[-0.5, 0.3], [0.0, 1.0]]) * (0.03 / (args.steps * dt))
    v0 = X @ W.T
    j2 = args.stress == "j2"
    props = matrix_props(mode="fem")

    def fresh():
        F_old = np.zeros((m, 2, 2))
        F_old[:, 0, 0] = F_old[:, 1, 1] = 1.0
        return (np.empty((m, 2, 2)), np.zeros((m, 6)), np.empty_like(X), F_old,
                np.zeros((m, 6)), np.zeros((m, 4)), props)
    run(model, x0.copy(), v0.copy(), 1.0 / mass, dt, 1, lam, mu, fresh(), j2)   # compile
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"FEM Q4 element kernel: {m} quads, {len(X)} nodes, theta = {args.theta} deg, "
          f"{args.steps} steps x best of 5, stress {args.stress}; numba {numba.__version__} ({numba.threading_layer()}, "
          f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}), "
          f"max threads {numba.config.NUMBA_NUM_THREADS}, {os.cpu_count()} cpus, load average {load:.1f}")
    results = {}
    for nt in (1, 2):
        if nt > numba.config.NUMBA_NUM_THREADS:
            continue
        numba.set_num_threads(nt)
        x, v = x0.copy(), v0.copy()
        run(model, x, v, 1.0 / mass, dt, 2, lam, mu, fresh(), j2)      # warm-up (JIT, caches)
        best = math.inf
        for _ in range(5):
            x, v = x0.copy(), v0.copy()
            bufs = fresh()
            t0 = time.perf_counter()
            run(model, x, v, 1.0 / mass, dt, args.steps, lam, mu, bufs, j2)
            best = min(best, time.perf_counter() - t0)
        rate = m * args.steps / best
        results[nt] = x.copy()
        if j2:
            print(f"    (threads={nt}: {np.mean(bufs[5][:, 0] > 0):.0%} of the elements yielded)")
        print(f"  threads={nt}: {best / args.steps * 1e6:8.1f} us/step  {rate:.3e} element-cycles/s")
    if len(results) == 2:
        print(f"  1 vs 2 threads bit-identical: {np.array_equal(results[1], results[2])}")


if __name__ == "__main__":
    main()
