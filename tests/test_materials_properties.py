"""Property-based tests: every model driven by random strain-increment histories.

Invariants: no NaN; dissipation (plastic, damage, cohesive) never negative; the matrix
stress never outside its yield surface beyond round-off (1e-12 relative: the return map
scales the deviator to σ_y exactly, only the product's rounding remains); damage flags and
cohesive damage never decrease. max_examples is modest to keep CI fast; the kernels are
compiled once per session (cache=True).
"""

import math
import os

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cfrpcut.materials import props as P
from cfrpcut.materials.cohesive import cohesive_update
from cfrpcut.materials.ehm import ehm_update
from cfrpcut.materials.fibre import fibre_update
from cfrpcut.materials.matrix import flow_stress, matrix_stress_update, matrix_update
from cfrpcut.materials.voigt import von_mises

MAT = {m: P.matrix_props(mode=m) for m in ("sph", "fem")}
FIB = {m: P.fibre_props(mode=m, fibre_angle_deg=37.0) for m in ("sph", "fem")}
EHM = P.ehm_props(fibre_angle_deg=135.0)
COH = P.cohesive_props(element_length_m=1e-6, GIIc_N_per_mm=0.08)

# CFRPCUT_HYPOTHESIS_EXAMPLES=2000 for a deeper local search; CI keeps 40
SETTINGS = settings(max_examples=int(os.environ.get("CFRPCUT_HYPOTHESIS_EXAMPLES", "40")),
                    deadline=None)
incr = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=6, max_size=6)
history = st.lists(incr, min_size=1, max_size=30)


@SETTINGS
@given(history, st.sampled_from(["sph", "fem"]), st.floats(1e-4, 5e-2))
def test_matrix_small_strain_histories(h, mode, scale):
    props = MAT[mode]
    sbar, s, sig = np.zeros(6), np.zeros(4), np.zeros(6)
    for de in h:
        old = s.copy()
        dwp, dwd = matrix_stress_update(sbar, s, np.asarray(de) * scale, props, sig)
        assert np.isfinite(sig).all() and np.isfinite(sbar).all()
        assert dwp >= 0.0 and dwd >= 0.0
        assert s[0] >= old[0] and s[1] >= old[1] and s[2] >= old[2] and s[3] >= old[3]
        assert von_mises(sbar) <= flow_stress(s[0], props) * (1 + 1e-12)
        fac = 1 - props[P.MAT_D] if s[2] else 1.0
        assert np.array_equal(sig, fac * sbar)


def _F(base, de, scale):
    """F_new = (I + scale·A) F_old with A a random (non-symmetric) matrix: stretch+spin."""
    A = np.asarray(de[:6] + de[:3], float).reshape(3, 3)
    return (np.eye(3) + scale * A) @ base


@SETTINGS
@given(history, st.sampled_from(["sph", "fem"]), st.floats(1e-4, 3e-2))
def test_matrix_large_deformation_histories(h, mode, scale):
    props = MAT[mode]
    shat, s, sig = np.zeros(6), np.zeros(4), np.zeros(6)
    F = np.eye(3)
    for de in h:
        Fn = _F(F, de, scale)
        if np.linalg.det(Fn) <= 0.05:
            break
        ok, dwp, dwd = matrix_update(F, Fn, shat, s, props, sig)
        assert ok
        assert np.isfinite(sig).all() and dwp >= 0.0 and dwd >= 0.0
        assert von_mises(shat) <= flow_stress(s[0], props) * (1 + 1e-12)
        # the Cauchy stress is the rotated effective stress: same von Mises (invariant)
        fac = 1 - props[P.MAT_D] if s[2] else 1.0
        assert abs(von_mises(sig) - fac * von_mises(shat)) <= 1e-9 * max(1.0, von_mises(shat))
        F = Fn


@SETTINGS
@given(history, st.sampled_from(["sph", "fem"]), st.floats(1e-4, 1e-2))
def test_fibre_and_ehm_histories(h, mode, scale):
    props = FIB[mode]
    s, sig = np.zeros(2), np.zeros(6)
    e_state, e_sig = np.zeros(2), np.zeros(6)
    F = np.eye(3)
    for de in h:
        Fn = _F(F, de, scale)
        if np.linalg.det(Fn) <= 0.05:
            break
        old = s.copy()
        ok, released = fibre_update(Fn, s, props, sig)
        assert ok and np.isfinite(sig).all() and released >= 0.0
        assert s[0] >= old[0] and s[1] >= old[1]
        if mode == "fem":
            assert s[0] == 0.0
        assert ehm_update(Fn, e_state, EHM, e_sig) and np.isfinite(e_sig).all()
        assert not e_state.any()
        F = Fn


@SETTINGS
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)), min_size=1,
                max_size=40), st.floats(1e-9, 1e-6))
def test_cohesive_histories(h, scale):
    s, t = np.zeros(3), np.zeros(3)
    dn = ds1 = ds2 = 0.0
    for a, b, c in h:
        dn += a * scale
        ds1 += b * scale
        ds2 += c * scale
        d_old, w_old = s[0], s[2]
        dw = cohesive_update(dn, ds1, ds2, s, COH, t)
        assert np.isfinite(t).all() and dw >= 0.0
        assert d_old <= s[0] <= 1.0                        # never heals
        assert s[2] == w_old + dw
        # the traction never exceeds the undamaged penalty response
        K = COH[P.COH_K]
        assert math.hypot(t[1], t[2]) <= K * math.hypot(ds1, ds2) * (1 + 1e-12) + 1e-300
        if dn < 0:
            assert t[0] == K * dn
