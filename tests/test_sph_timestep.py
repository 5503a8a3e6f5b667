"""The SPH stable step: the closed form, and that the default CFL is inside the measured limit."""

import numba
import numpy as np
from sph_support import Sim, lattice

from cfrpcut.sph import equations as eq
from cfrpcut.sph.timestep import CFL, CFL_ACCEL, stable_dt

DX = 1e-6


def test_stable_dt_closed_form():
    h, alpha, beta = 1.3e-6, 0.1, 0.0
    c = np.array([2300.0, 11500.0, 4000.0])
    v = np.zeros((3, 2))
    a = np.zeros((3, 2))
    # the stiffest particle decides: cfl h / (c_max (1 + 1.2 α))
    # (equal up to the last-bit rounding of the same formula: rtol 1e-14)
    assert np.isclose(stable_dt(h, c, v, a, alpha, beta, CFL, CFL_ACCEL),
                      CFL * h / (11500.0 * (1 + 1.2 * alpha)), rtol=1e-14, atol=0)
    v[0] = (3.0, 4.0)
    dt = stable_dt(h, c[:1], v[:1], a[:1], alpha, 1.0, CFL, CFL_ACCEL)
    assert np.isclose(dt, CFL * h / (2300.0 * (1 + 1.2 * alpha) + 2.2 * 5.0), rtol=1e-14, atol=0)
    # a huge acceleration takes over: cfl_a √(h/|a|)
    a[0] = (0.0, 1e18)
    dt = stable_dt(h, c[:1], np.zeros((1, 2)), a[:1], alpha, beta, CFL, CFL_ACCEL)
    assert np.isclose(dt, CFL_ACCEL * np.sqrt(h / 1e18), rtol=1e-14, atol=0)


def test_default_cfl_is_stable_and_twice_it_too():
    # the free block with a smooth velocity field (the energy-balance scene) stays bounded at
    # the default cfl and at 2×cfl (measured limit between 1.1 and 1.3, docs/sph.md); at 3×cfl
    # (1.5) the step is unstable and the kinetic energy explodes: the limit is where it is said
    numba.set_num_threads(1)
    try:
        x = lattice(20, 20, DX)
        out = []
        for f in (1.0, 2.0, 3.0):
            s = Sim(x, DX, tc_mode=eq.TENSILE_HOURGLASS, tc_coef=1.0, cfl=f * CFL)
            s.v[: s.n_real, 0] = 2.0 * np.sin(np.pi * x[:, 1] / (20 * DX))
            s.forces()
            k0 = s.kinetic()
            for _ in range(400):
                s.step()
                if not np.isfinite(s.kinetic()) or s.kinetic() > 1e3 * k0:
                    break
            out.append(s.kinetic() / k0)
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert out[0] <= 1.0 and out[1] <= 1.0
    assert not np.isfinite(out[2]) or out[2] > 1e3
