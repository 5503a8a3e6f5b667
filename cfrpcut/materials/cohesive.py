"""Fibre–matrix interface for FEM: bilinear mixed-mode traction–separation (Camanho–Dávila).

Inputs are the separations of a zero-thickness cohesive point in its (co-rotated) local
frame: δn (normal, > 0 opening) and two shears δs1, δs2. One penalty K for all modes
(default K = κ·E_matrix/ℓ, ``props.cohesive_penalty_stiffness``).

* Effective opening δm = √(⟨δn⟩² + δs²), δs = √(δs1² + δs2²); compression is not an opening.
* Initiation, quadratic nominal stress, normal traction only in tension:
  (⟨tn⟩/N)² + (ts/S)² = 1 with t = K δ  ⇒  δ0 = 1 / (K √((⟨δn⟩/(δm N))² + (δs/(δm S))²)).
* Evolution, energy based, Benzeggagh–Kenane with mode ratio B = G_II/(G_I + G_II)
  = δs²/δm² (single K): Gc(B) = GIc + (GIIc − GIc)·B^η, δf = 2 Gc(B)/(K δ0).
  With GIc = GIIc (the paper gives one Gc, data.md) it is identical to the power law.
* Damage d = δf(δm − δ0)/(δm(δf − δ0)) clipped to [0, 1], never decreasing
  (d = max(d_old, d_trial)): unloading and reloading follow the secant (1 − d)K.
* Tractions: tn = (1 − d)K δn if δn > 0 else K δn (compression: penalty, no damage);
  ts_i = (1 − d) K δs_i.
* Dissipation per unit area: with δ(d) = δ0 δf / (δf − d(δf − δ0)) the opening at which
  the current mode reaches d, Δw = ½ K δ(d_old) δ(d_new) (d_new − d_old). For a fixed
  mode this is exact for any step size (the integrand ½Kδ² dd/dδ is constant on the
  softening branch), so a full separation dissipates exactly Gc(B); it is ≥ 0 always.

State per point: [d, max δm seen (m), dissipated energy (J/m²)].
"""

from __future__ import annotations

import math

from numba import njit

from .props import COH_ETA, COH_GIC, COH_GIIC, COH_K, COH_N, COH_S


@njit(cache=True, inline="always")
def cohesive_update(dn, ds1, ds2, state, props, traction):
    """Cohesive point update. dn, ds1, ds2: separations (m); state (3,) in/out;
    props ``cohesive_props()``; traction (3,) out [tn, ts1, ts2] (Pa).
    Returns the dissipated energy increment per unit area (J/m²)."""
    K = props[COH_K]
    d_old = state[0]
    dnp = dn if dn > 0.0 else 0.0
    ds = math.hypot(ds1, ds2)
    dm = math.hypot(dnp, ds)
    dw = 0.0
    d_new = d_old
    if dm > 0.0:
        if dm > state[1]:
            state[1] = dm
        # direction cosines first: no underflow for tiny (even subnormal) openings
        a = (dnp / dm) / props[COH_N]
        b = (ds / dm) / props[COH_S]
        d0 = 1.0 / (K * math.sqrt(a * a + b * b))
        gc = props[COH_GIC]
        if props[COH_GIIC] != gc and ds > 0.0:     # BK term (pow is costly: skip if GIc = GIIc)
            B = (ds / dm) * (ds / dm)
            gc += (props[COH_GIIC] - gc) * B ** props[COH_ETA]
        df = 2.0 * gc / (K * d0)
        if dm > d0:
            dt = df * (dm - d0) / (dm * (df - d0))
            if dt > 1.0:
                dt = 1.0
            if dt > d_old:
                d_new = dt
                da = d0 * df / (df - d_old * (df - d0))
                db = d0 * df / (df - d_new * (df - d0))
                dw = 0.5 * K * da * db * (d_new - d_old)
    state[0] = d_new
    state[2] += dw
    sec = (1.0 - d_new) * K
    traction[0] = sec * dn if dn > 0.0 else K * dn
    traction[1] = sec * ds1
    traction[2] = sec * ds2
    return dw


@njit(cache=True, inline="always")
def cohesive_stored_energy(dn, ds1, ds2, state, props):
    """Recoverable energy per unit area at the given separation (J/m²):
    ½(1 − d)K(⟨δn⟩² + δs²) + ½K⟨−δn⟩². What is lost when a cohesive point is removed by
    connectivity (the FEM solver sets state[0] = 1 and books this as eroded energy)."""
    K = props[COH_K]
    dnp = dn if dn > 0.0 else 0.0
    dnc = dn - dnp
    return 0.5 * (1.0 - state[0]) * K * (dnp * dnp + ds1 * ds1 + ds2 * ds2) + 0.5 * K * dnc * dnc
