"""Trivial force contributors for the engine's own tests, benchmark and as the worked example
of how a method plugs in: linear springs between node pairs, per-DOF anchor springs, constant
nodal loads, mass-proportional damping.

The pattern every method follows (docs/engine.md):

* a contributor `rhs(x, v, f, active, step, t, dt, out, data)`: adds its forces into f,
  lowers out[O_DT] to its stable step for the *physical* masses, and keeps its energy terms
  in out (cumulative, persistent: out is part of the state);
* a block loop `run_block(E, data, n_steps, hist)` written in the method's own module from the
  engine's kernels. Numba 0.68 does not hit its cache for a function that takes another
  jitted function as an argument, nor for a closure over one (the dispatcher is part of the
  type / the pickled closure), so each method owns this ten-line loop and everything is cached.

`data` for the springs contributor (see `springs_data`):
(pairs (p, 2) int64, k_pair (p,), l0 (p,), k_anchor (n, 2), x_anchor (n, 2), load (n, 2),
 x_ref (n, 2), m_phys (n,), k_node (n,) scratch, prm (4,) = [alpha, nan_step, nan_node, dt_report])
"""

import math

import numpy as np
from numba import njit

from cfrpcut.engine.kernels import begin_step, finish_step, should_stop, start_finish, start_prepare
from cfrpcut.engine.layout import I_STARTED, I_STEP, O_DT, O_INTERNAL, O_VISCOUS, S_DT, S_TIME


def springs_data(n, pairs=None, k_pair=None, l0=None, x=None, k_anchor=None, x_anchor=None,
                 load=None, mass=None, alpha=0.0, nan_step=-1, nan_node=0, dt_report=0.0):
    """The ordered dict of the springs contributor's arrays (state.method)."""
    pairs = np.zeros((0, 2), np.int64) if pairs is None else np.asarray(pairs, np.int64).reshape(-1, 2)
    p = pairs.shape[0]
    if l0 is None and x is not None and p:
        l0 = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    xr = np.zeros((n, 2)) if x is None else np.asarray(x, np.float64).copy()

    def per_node(a):
        return np.zeros((n, 2)) if a is None else np.broadcast_to(np.asarray(a, np.float64), (n, 2)).copy()

    return dict(
        pairs=pairs,
        k_pair=np.broadcast_to(np.asarray(0.0 if k_pair is None else k_pair, np.float64), (p,)).copy(),
        l0=np.zeros(p) if l0 is None else np.asarray(l0, np.float64).copy(),
        k_anchor=per_node(k_anchor),
        x_anchor=xr.copy() if x_anchor is None else np.asarray(x_anchor, np.float64).copy(),
        load=per_node(load),
        x_ref=xr,
        m_phys=np.asarray(mass, np.float64).copy(),
        k_node=np.zeros(n),
        prm=np.array([alpha, nan_step, nan_node, dt_report], np.float64),
    )


@njit(cache=True)
def springs_rhs(x, v, f, active, step, t, dt, out, data):
    """Springs, anchors, constant loads, damping. Energy: out[O_INTERNAL] = spring + anchor
    potential − load work (a state function, set); out[O_VISCOUS] += α m |v|² dt (cumulative).
    Stable step (Gershgorin on the stiffness, OpenRadioss' nodal estimate, A3): √(2 m / Σk)."""
    pairs, kp, l0, ka, xa, load, xref, mp, kn, prm = data
    n = x.shape[0]
    for i in range(n):
        kn[i] = ka[i, 0] if ka[i, 0] > ka[i, 1] else ka[i, 1]
    epot = 0.0
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        ll = math.sqrt(dx * dx + dy * dy)
        ext = ll - l0[s]
        fs = kp[s] * ext / ll
        f[i, 0] += fs * dx
        f[i, 1] += fs * dy
        f[j, 0] -= fs * dx
        f[j, 1] -= fs * dy
        epot += 0.5 * kp[s] * ext * ext
        kn[i] += kp[s]
        kn[j] += kp[s]
    alpha = prm[0]
    visc = 0.0
    for i in range(n):
        for d in range(2):
            u = x[i, d] - xa[i, d]
            f[i, d] -= ka[i, d] * u
            epot += 0.5 * ka[i, d] * u * u
            f[i, d] += load[i, d]
            epot -= load[i, d] * (x[i, d] - xref[i, d])
            if alpha > 0.0:
                # f = -alpha m v with the inertial (scaled) mass would change the damping ratio
                # with f; alpha multiplies the physical mass here
                f[i, d] -= alpha * mp[i] * v[i, d]
                visc += alpha * mp[i] * v[i, d] * v[i, d] * dt
    out[O_INTERNAL] = epot
    out[O_VISCOUS] += visc
    dtc = np.inf
    for i in range(n):
        if kn[i] > 0.0:
            d = math.sqrt(2.0 * mp[i] / kn[i])
            if d < dtc:
                dtc = d
    if prm[3] > 0.0 and prm[3] < dtc:
        dtc = prm[3]
    if dtc < out[O_DT]:
        out[O_DT] = dtc
    if step == int(prm[1]):      # NaN injection for the health-check test
        f[int(prm[2]), 0] = np.nan


@njit(cache=True)
def run_block(E, data, n_steps, hist):
    """The block loop of the springs contributor: the template every method copies."""
    x, v, f, active, sc, isc, out = E[0], E[1], E[2], E[6], E[22], E[23], E[24]
    if isc[I_STARTED] == 0:
        start_prepare(E)
        springs_rhs(x, v, f, active, isc[I_STEP], sc[S_TIME], sc[S_DT], out, data)
        start_finish(E, hist)
    done = 0
    while done < n_steps and not should_stop(E):
        begin_step(E)
        springs_rhs(x, v, f, active, isc[I_STEP], sc[S_TIME], sc[S_DT], out, data)
        finish_step(E, hist)
        done += 1
    return done


def grid(nx, ny, spacing, origin=(0.0, 0.0)):
    """Nodes of an nx × ny grid (row-major, x fastest) and its spring pairs: horizontal,
    vertical and both diagonals (a stable 2D lattice)."""
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))
    x = np.column_stack([origin[0] + spacing * ix.ravel(), origin[1] + spacing * iy.ravel()])
    idx = (iy * nx + ix)
    pairs = []
    pairs.append(np.column_stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()]))
    pairs.append(np.column_stack([idx[:-1, :].ravel(), idx[1:, :].ravel()]))
    pairs.append(np.column_stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()]))
    pairs.append(np.column_stack([idx[:-1, 1:].ravel(), idx[1:, :-1].ravel()]))
    return x, np.vstack(pairs).astype(np.int64)
