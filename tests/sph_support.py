"""Test-only scaffolding for the SPH tests: a lattice, a plane-strain isotropic linear-elastic
(hypoelastic, Jaumann) stress update and a tiny velocity-Verlet loop.

The shared engine (issue 4) and the material kernels (issue 3) replace this in production; it
lives here so the SPH passes can be verified on their own. No tests in this module.
"""

import numpy as np
from numba import njit, prange

from cfrpcut.sph import equations as eq
from cfrpcut.sph import ghosts as gh
from cfrpcut.sph.gradient import LAMBDA_FLOOR, kinematics
from cfrpcut.sph.kernels import WENDLAND_C2, kernel_w
from cfrpcut.sph.neighbours import VerletList, carry_pair_state
from cfrpcut.sph.timestep import CFL, CFL_ACCEL, longitudinal_modulus_isotropic, stable_dt

# epoxy matrix (the numbers; the project's constants are in cfrpcut.materials.data)
E_MATRIX = 2.96e9
NU_MATRIX = 0.4
RHO_MATRIX = 1200.0


def lame(E, nu):
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


def lattice(nx, ny, dx, x0=0.0, y0=0.0):
    """Square lattice (n, 2), row-major (x fast), first particle at (x0, y0)."""
    gx, gy = np.meshgrid(x0 + dx * np.arange(nx), y0 + dx * np.arange(ny))
    return np.ascontiguousarray(np.stack([gx.ravel(), gy.ravel()], axis=1))


@njit(cache=True, parallel=True)
def elastic_update(stress, gradv, dt, lam, mu, n_real):
    """σ ← σ + dt (λ tr D I + 2μ D + W σ − σ W), plane strain (D_zz = 0), real particles only."""
    for i in prange(n_real):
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


class Sim:
    """Velocity Verlet over the SPH passes, for tests (the engine's loop in miniature).

    Real particles [0, n_real), ghosts after them. `fixed` (bool, n_real) particles have a
    prescribed velocity `v_fixed(t)` (a function returning (2,) or (n_fixed, 2)); the others move.
    """

    def __init__(self, x, dx, h_over_dx=1.3, rho=RHO_MATRIX, E=E_MATRIX, nu=NU_MATRIX,
                 alpha=0.1, beta=0.0, eta=0.1, av_mode=eq.AV_APPROACHING, tc_mode=eq.TENSILE_OFF, tc_coef=0.0, ts_n=4,
                 skin_over_dx=0.3, kind=WENDLAND_C2, fixed=None, v_fixed=None, ghosts=None,
                 cfl=CFL, pair_state=False):
        self.n_real = x.shape[0]
        self.pair_state = pair_state  # hourglass pair errors carried per pair (docs/sph.md)
        self.eps_pair = np.zeros((0, 2))
        self.ghosts = ghosts
        ng = 0 if ghosts is None else len(ghosts)
        n = self.n_real + ng
        self.dx = dx
        self.h = h_over_dx * dx
        self.kind = kind
        self.x = np.zeros((n, 2))
        self.x[: self.n_real] = x
        self.v = np.zeros((n, 2))
        self.rho = np.full(n, rho)
        self.m = np.full(n, rho * dx * dx)
        self.stress = np.zeros((n, 6))
        self.F = np.zeros((n, 2, 2))
        self.F[:, 0, 0] = 1.0
        self.F[:, 1, 1] = 1.0
        self.lc = np.zeros((n, 2, 2))
        self.gradv = np.zeros((n, 2, 2))
        self.force = np.zeros((n, 2))
        self.fterm = np.zeros((n, 6))
        self._rates = np.zeros(3)
        self._rates_old = np.zeros(3)
        self.p_stress = np.zeros(n)
        self.p_visc = np.zeros(n)
        self.p_ts = np.zeros(n)
        self.lam, self.mu = lame(E, nu)
        M = longitudinal_modulus_isotropic(E, nu)
        self.c = np.full(n, np.sqrt(M / rho))
        self.alpha, self.beta, self.eta, self.av_mode = alpha, beta, eta, av_mode
        self.tc_mode, self.tc_coef, self.ts_n = tc_mode, tc_coef, ts_n
        self.x_ref = self.x.copy()  # hourglass control: reference positions (F maps them to x)
        self.e_hg = np.full(n, E)
        self.w_dp = kernel_w(kind, dx, self.h)
        self.vl = VerletList(self.h, skin_over_dx * dx)
        self.fixed = np.zeros(self.n_real, bool) if fixed is None else fixed
        self.v_fixed = v_fixed
        self.cfl = cfl
        self.t = 0.0
        self.steps = 0
        # −(work of each force part): stored by the stress, dissipated by the viscosity,
        # absorbed by the artificial stress (trapezoid over each step at v_{n+½}); the balance
        # KE + e_stress + e_visc + e_ts = KE_0 holds without fixed particles (docs/sph.md)
        self.e_stress = 0.0
        self.e_visc = 0.0
        self.e_ts = 0.0
        self._refresh_ghost_kinematics()
        self.forces()
        self.dt = self.stable_dt()

    def stable_dt(self):
        nr = self.n_real
        return stable_dt(self.h, self.c[:nr], self.v[:nr], np.zeros((nr, 2)), self.alpha,
                         self.beta, self.cfl, CFL_ACCEL)

    # ghosts --------------------------------------------------------------------------------
    def _refresh_ghost_kinematics(self):
        g = self.ghosts
        if g is None:
            return
        gh.ghost_positions(self.x, self.n_real, g.src, g.t, g.b)
        gh.ghost_positions(self.x_ref, self.n_real, g.src, g.t, g.b)
        gh.ghost_vectors(self.v, self.n_real, g.src, g.t)
        gh.ghost_scalars(self.rho, self.n_real, g.src)

    def _refresh_ghost_tensors(self):
        g = self.ghosts
        if g is None:
            return
        gh.ghost_tensors(self.lc, self.n_real, g.src, g.t)
        gh.ghost_tensors(self.gradv, self.n_real, g.src, g.t)

    def _refresh_ghost_stress(self):
        g = self.ghosts
        if g is None:
            return
        gh.ghost_voigt(self.stress, self.n_real, g.src, g.t)
        gh.ghost_tensors(self.F, self.n_real, g.src, g.t)

    # passes --------------------------------------------------------------------------------
    def kinematics(self):
        if self.pair_state and self.vl.needs_rebuild(self.x):
            old = (self.vl.start, self.vl.nbr, self.eps_pair)
            self.vl.build(self.x)
            eps = np.zeros((len(self.vl.nbr), 2))
            if old[0] is not None:
                carry_pair_state(*old, self.vl.start, self.vl.nbr, eps)
            self.eps_pair = eps
        self.vl.update(self.x)
        vol = self.m / self.rho
        kinematics(self.x, self.v, vol, self.vl.start, self.vl.nbr, self.h, self.kind,
                   LAMBDA_FLOOR, self.lc, self.gradv)
        self._refresh_ghost_tensors()

    def forces(self):
        self.kinematics()
        self._rhs()

    def _rhs(self):
        self.force[:] = 0.0  # rhs adds into f, as every engine contributor does
        if self.pair_state:
            eq.rhs_dir(self.x, self.v, self.m, self.rho, self.stress, self.lc, self.gradv,
                       self.c, self.vl.start, self.vl.nbr, self.h, self.kind, self.alpha,
                       self.beta, self.eta, self.av_mode, self.tc_mode, self.tc_coef, self.ts_n,
                       self.w_dp, self.x_ref, self.F, self.e_hg, np.zeros((0, eq.HG_NSHAPE)),
                       False, False, self.force, self.fterm, self.p_stress, self.p_visc,
                       self.p_ts, np.empty(len(self.x)), self.eps_pair)
            return
        eq.rhs(self.x, self.v, self.m, self.rho, self.stress, self.lc, self.gradv, self.c,
               self.vl.start, self.vl.nbr, self.h, self.kind, self.alpha, self.beta, self.eta,
               self.av_mode, self.tc_mode, self.tc_coef, self.ts_n, self.w_dp, self.x_ref,
               self.F, self.e_hg,
               self.force, self.fterm, self.p_stress, self.p_visc, self.p_ts)

    def step(self):
        nr = self.n_real
        dt = self.dt
        free = ~self.fixed
        x, v = self.x[:nr], self.v[:nr]
        v[free] += 0.5 * dt * self.force[:nr][free] / self.m[:nr][free, None]
        if self.fixed.any():
            v[self.fixed] = self.v_fixed(self.t + 0.5 * dt)
        eq.term_work_rates(self.fterm, self.v, nr, self._rates_old)
        x += dt * v
        self._refresh_ghost_kinematics()
        self.kinematics()
        eq.update_deformation(self.F[:nr], self.rho[:nr], self.gradv[:nr], dt)
        if self.pair_state:
            eq.advance_pair_errors(self.x, self.v, self.gradv, self.vl.start, self.vl.nbr, dt,
                                   self.eps_pair)
        elastic_update(self.stress, self.gradv, dt, self.lam, self.mu, nr)
        self._refresh_ghost_kinematics()  # ρ of the ghosts
        self._refresh_ghost_stress()
        self._rhs()
        eq.term_work_rates(self.fterm, self.v, nr, self._rates)
        w = 0.5 * dt * (self._rates_old + self._rates)
        self.e_stress -= w[0]
        self.e_visc -= w[1]
        self.e_ts -= w[2]
        v[free] += 0.5 * dt * self.force[:nr][free] / self.m[:nr][free, None]
        self.t += dt
        if self.fixed.any():
            v[self.fixed] = self.v_fixed(self.t)
        self.steps += 1

    def kinetic(self):
        nr = self.n_real
        return 0.5 * float(np.sum(self.m[:nr, None] * self.v[:nr] ** 2))
