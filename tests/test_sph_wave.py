"""Longitudinal pulse in uniaxial strain travels at √(M/ρ) (isotropic epoxy matrix)."""

import numba
import numpy as np
import pytest
from sph_support import E_MATRIX, NU_MATRIX, RHO_MATRIX, Sim, lattice

from cfrpcut.sph import equations as eq
from cfrpcut.sph.ghosts import Ghosts
from cfrpcut.sph.timestep import longitudinal_modulus_isotropic

DX = 1e-6
H = 1.3 * DX


@pytest.fixture(autouse=True)
def one_thread():
    # small scenes: one thread avoids fork-join waits on a loaded machine (results are
    # thread-independent, tested in test_sph_equations)
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def half_amplitude_arrival(t, v):
    """Time at which v first reaches half of its maximum (linear interpolation)."""
    a = v.max()
    k = int(np.argmax(v >= 0.5 * a))
    return t[k - 1] + (0.5 * a - v[k - 1]) * (t[k] - t[k - 1]) / (v[k] - v[k - 1]), a


def pulse_speed(V0, tc_mode=eq.TENSILE_HOURGLASS, tc_coef=1.0):
    """Two-station speed c/c0 of a sin² pulse of peak particle velocity V0 (> 0: compression)."""
    nx, ny = 260, 4
    x = lattice(nx, ny, DX)
    # roller lateral boundaries: mirror planes half a spacing outside the outer rows, ghosts
    # within the list radius → exact uniaxial strain (v_y = 0 by symmetry)
    w = 2 * H + 0.3 * DX
    g = Ghosts.concat(Ghosts.mirror(x, 1, -0.5 * DX, w), Ghosts.mirror(x, 1, (ny - 0.5) * DX, w))
    M = longitudinal_modulus_isotropic(E_MATRIX, NU_MATRIX)
    c0 = np.sqrt(M / RHO_MATRIX)
    # a smooth sin² velocity pulse of wavelength λ = 40 spacings (≥ 30), driven by the
    # three-column fixed layer at the left end; 5 cm/s (strain 2e-5: linear)
    lam_w = 40 * DX
    T = lam_w / c0

    def v_drive(t):
        return np.array([V0 * np.sin(np.pi * t / T) ** 2 if t < T else 0.0, 0.0])

    s = Sim(x, DX, ghosts=g, alpha=0.1, fixed=x[:, 0] < 2.5 * DX, v_fixed=v_drive,
            tc_mode=tc_mode, tc_coef=tc_coef)
    st1, st2 = 60 * DX, 180 * DX
    c1 = np.abs(x[:, 0] - st1) < 0.1 * DX
    c2 = np.abs(x[:, 0] - st2) < 0.1 * DX
    t_end = (st2 + 1.2 * lam_w) / c0  # before the reflection from the free end (x = 260Δx)
    ts, v1, v2 = [], [], []
    while s.t < t_end:
        s.step()
        ts.append(s.t)
        v1.append(s.v[: s.n_real][c1, 0].mean())
        v2.append(s.v[: s.n_real][c2, 0].mean())
    ts = np.array(ts)
    sg = np.sign(V0)
    t1, a1 = half_amplitude_arrival(ts, sg * np.array(v1))
    t2, a2 = half_amplitude_arrival(ts, sg * np.array(v2))
    c = (st2 - st1) / (t2 - t1)
    return c / c0, a2 / a1, np.abs(s.v[: s.n_real, 1]).max() / abs(V0)


@pytest.mark.parametrize("V0", [0.05, -0.05])
def test_longitudinal_pulse_speed_matrix(V0):
    # compression and tension pulses, with the default tensile/hourglass control on
    c_ratio, att, vy = pulse_speed(V0)
    # 2 %: at λ = 40Δx the SPH dispersion of the Wendland C2 kernel at h = 1.3Δx is < 0.5 %
    # (measured 0.4 % slow), the step's time-discretisation error is O((c dt/λ)²) < 1e-3, and
    # the two-station half-amplitude timing is interpolated to ≪ dt; a free-surface (plate)
    # wave, √(E/ρ(1−ν²)), would be 25 % slower and fail
    assert abs(c_ratio - 1) < 0.02
    # uniaxial strain: no lateral motion beyond round-off. The largest round-off is that of the
    # hourglass pair error ε_ij = ½(F_i + F_j)X_ij − x_ij, a difference of two Δx-sized lengths
    # that agree to ~1e-5 here, i.e. ~1e-16/1e-5 ≈ 1e-11 relative (measured 5e-11 of V0)
    assert vy < 1e-9
    # α = 0.1 attenuates the pulse only a little over 120 spacings (< 5 %); dispersion reshapes
    # the peak by ~1 % either way (measured 0.982 in compression, 1.007 in tension, where the
    # viscosity acts only on the approaching tail)
    assert 0.95 < att < 1.02


def test_artificial_stress_softens_tension():
    # why the hourglass control is the default: Monaghan's artificial stress acts on smooth
    # fields too, as an extra stress −ε c σ⁺ with c = Σ V_j f^n (−F) x_ij² ≈ 0.46 at h = 1.3Δx:
    # the tensile modulus drops by ε c ≈ 14 %, the tensile pulse is ≈ 8 % slow (measured 0.922)
    c_ratio, _, _ = pulse_speed(-0.05, eq.TENSILE_ARTIFICIAL_STRESS, 0.3)
    assert c_ratio < 0.95
