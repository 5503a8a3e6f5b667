"""Throughput of the full 2D SPH step: neighbour maintenance + kinematics + a simple stress update
+ right-hand side (stress divergence, artificial viscosity α = 0.1, hourglass control by default)
+ deformation gradient and density + integration (velocity Verlet), one RHS evaluation per step.

    NUMBA_NUM_THREADS=2 python benchmarks/bench_sph.py [--nx 250 --ny 200 --steps 200]

Prints, for h = 1.3 and 1.5 spacings and 1 and 2 threads: particles, mean neighbours (within the
list radius 2h + skin and within the support 2h), particle-steps/s, RHS evaluations/s, rebuilds.
JIT compilation and a warm-up of 20 steps are excluded; the best of --repeat timed runs is
printed (the machine is shared), with the process CPU time per step beside the wall time: on a
loaded machine wall-clock figures for 2 threads are limited by the other processes, and
particle-steps per CPU-second shows the code's own cost. The 1-minute load average is printed. The stress update is the isotropic
hypoelastic (Jaumann) law of the tests, standing in for the shared material kernels.
"""

import argparse
import math
import os
import time

# GNU OpenMP threads spin while waiting; on a shared, oversubscribed machine that halves the
# 2-thread throughput (measured 2.5e5 vs 4.8e5 particle-steps/s). Must be set before numba's
# first parallel call; an explicit setting in the environment wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402
import numpy as np
from numba import njit, prange  # noqa: E402

from cfrpcut.sph import equations as eq
from cfrpcut.sph.gradient import LAMBDA_FLOOR, kinematics
from cfrpcut.sph.kernels import WENDLAND_C2, kernel_w
from cfrpcut.sph.neighbours import VerletList, cell_sort
from cfrpcut.sph.timestep import CFL, longitudinal_modulus_isotropic

E, NU, RHO = 2.96e9, 0.4, 1200.0


@njit(cache=True, parallel=True)
def stress_update(stress, gradv, dt, lam, mu):
    for i in prange(stress.shape[0]):
        dxx = gradv[i, 0, 0]
        dyy = gradv[i, 1, 1]
        dxy = 0.5 * (gradv[i, 0, 1] + gradv[i, 1, 0])
        w = 0.5 * (gradv[i, 0, 1] - gradv[i, 1, 0])
        tr = dxx + dyy
        sxx = stress[i, 0]
        syy = stress[i, 1]
        sxy = stress[i, 3]
        stress[i, 0] = sxx + dt * (lam * tr + 2 * mu * dxx + 2 * w * sxy)
        stress[i, 1] = syy + dt * (lam * tr + 2 * mu * dyy - 2 * w * sxy)
        stress[i, 2] = stress[i, 2] + dt * lam * tr
        stress[i, 3] = sxy + dt * (2 * mu * dxy + w * (syy - sxx))


@njit(cache=True, parallel=True)
def kick(v, force, m, dt_half):
    for i in prange(v.shape[0]):
        v[i, 0] += dt_half * force[i, 0] / m[i]
        v[i, 1] += dt_half * force[i, 1] / m[i]


@njit(cache=True, parallel=True)
def drift(x, v, dt):
    for i in prange(x.shape[0]):
        x[i, 0] += dt * v[i, 0]
        x[i, 1] += dt * v[i, 1]


class Scene:
    def __init__(self, nx, ny, dx, h_over_dx, skin_over_dx=0.3, tc=(eq.TENSILE_HOURGLASS, 1.0)):
        gx, gy = np.meshgrid(dx * np.arange(nx), dx * np.arange(ny))
        x = np.stack([gx.ravel(), gy.ravel()], 1)
        order = cell_sort(x, (2 * h_over_dx + skin_over_dx) * dx)[0]
        self.x = np.ascontiguousarray(x[order])
        n = len(self.x)
        self.n = n
        self.h = h_over_dx * dx
        # a smooth vortical velocity field of 10 m/s (the order of a scaled cutting speed):
        # particles move skin/2 = 0.15 µm in ~60 steps, so the lists do get rebuilt
        L = nx * dx
        self.v = np.zeros((n, 2))
        self.v[:, 0] = 10.0 * np.sin(2 * np.pi * self.x[:, 1] / L)
        self.v[:, 1] = 10.0 * np.sin(2 * np.pi * self.x[:, 0] / L)
        self.m = np.full(n, RHO * dx * dx)
        self.rho = np.full(n, RHO)
        self.stress = np.zeros((n, 6))
        self.F = np.zeros((n, 2, 2))
        self.F[:, 0, 0] = self.F[:, 1, 1] = 1.0
        self.lc = np.zeros((n, 2, 2))
        self.gradv = np.zeros((n, 2, 2))
        self.force = np.zeros((n, 2))
        self.fterm = np.zeros((n, 6))
        self.ps = np.zeros(n)
        self.pv = np.zeros(n)
        self.pt = np.zeros(n)
        self.c = np.full(n, math.sqrt(longitudinal_modulus_isotropic(E, NU) / RHO))
        self.lam = E * NU / ((1 + NU) * (1 - 2 * NU))
        self.mu = E / (2 * (1 + NU))
        self.w_dp = kernel_w(WENDLAND_C2, dx, self.h)
        self.vl = VerletList(self.h, skin_over_dx * dx)
        self.x_ref = self.x.copy()
        self.e_hg = np.full(n, E)
        self.tc_mode, self.tc_coef = tc
        self.dt = CFL * self.h / (self.c[0] * 1.12)
        self.vl.update(self.x)
        self.rhs()

    def rhs(self):
        self.force[:] = 0.0
        eq.rhs(self.x, self.v, self.m, self.rho, self.stress, self.lc, self.gradv, self.c,
               self.vl.start, self.vl.nbr, self.h, WENDLAND_C2, 0.1, 0.0, 0.1,
               eq.AV_APPROACHING, self.tc_mode, self.tc_coef, 4, self.w_dp, self.x_ref, self.F,
               self.e_hg, self.force, self.fterm, self.ps, self.pv, self.pt)

    def step(self):
        dt = self.dt
        kick(self.v, self.force, self.m, 0.5 * dt)
        drift(self.x, self.v, dt)
        self.vl.update(self.x)
        kinematics(self.x, self.v, self.m / self.rho, self.vl.start, self.vl.nbr, self.h,
                   WENDLAND_C2, LAMBDA_FLOOR, self.lc, self.gradv)
        eq.update_deformation(self.F, self.rho, self.gradv, dt)
        stress_update(self.stress, self.gradv, dt, self.lam, self.mu)
        self.rhs()
        kick(self.v, self.force, self.m, 0.5 * dt)

    def neighbours_in_support(self):
        st, nb, x = self.vl.start, self.vl.nbr, self.x
        i = np.repeat(np.arange(self.n), np.diff(st))
        d2 = ((x[i] - x[nb]) ** 2).sum(1)
        return float(np.count_nonzero(d2 < 4 * self.h * self.h)) / self.n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--nx", type=int, default=250)
    ap.add_argument("--ny", type=int, default=200)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--h", type=float, nargs="*", default=[1.3, 1.5])
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--control", choices=["hourglass", "artificial-stress", "off"], default="hourglass")
    a = ap.parse_args()
    print(f"load average (1 min) {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"control {a.control}, α = 0.1, Wendland C2, skin 0.3Δx")
    print(f"{'h/dx':>5} {'thr':>3} {'particles':>9} {'nbr(list)':>9} {'nbr(2h)':>7} "
          f"{'p-steps/s':>10} {'rhs/s':>7} {'p-steps/cpu-s':>13} {'rebuilds':>8}")
    for hf in a.h:
        for nt in a.threads:
            numba.set_num_threads(min(nt, numba.config.NUMBA_NUM_THREADS))
            tc = {"hourglass": (eq.TENSILE_HOURGLASS, 1.0),
                  "artificial-stress": (eq.TENSILE_ARTIFICIAL_STRESS, 0.3),
                  "off": (eq.TENSILE_OFF, 0.0)}[a.control]
            s = Scene(a.nx, a.ny, 1e-6, hf, tc=tc)
            for _ in range(20):  # JIT + warm-up
                s.step()
            wall = cpu = np.inf
            b0 = s.vl.builds
            for _ in range(a.repeat):
                t0 = time.perf_counter()
                c0 = time.process_time()
                for _ in range(a.steps):
                    s.step()
                wall = min(wall, time.perf_counter() - t0)
                cpu = min(cpu, time.process_time() - c0)
            rebuilds = (s.vl.builds - b0) / a.repeat
            print(f"{hf:5.2f} {numba.get_num_threads():3d} {s.n:9d} {s.vl.mean_neighbours():9.1f} "
                  f"{s.neighbours_in_support():7.1f} {s.n * a.steps / wall:10.3e} "
                  f"{a.steps / wall:7.1f} {s.n * a.steps / cpu:13.3e} {rebuilds:8.1f}", flush=True)


if __name__ == "__main__":
    main()
