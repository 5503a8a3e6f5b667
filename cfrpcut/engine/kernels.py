"""The engine's Numba building blocks: integrator, tool motion, penalty contact with Coulomb
friction, boundary conditions, energies, history and the health check.

A step (velocity Verlet, one force evaluation):

    begin_step(E)          v += dt/2 f/m ; x += dt v ; tool advances ; f = 0 ; step += 1,
                           time += dt (the state is at the new step)
    <contributor>(...)     adds its forces into f, reports its stable dt and energies in out
    finish_step(E, hist)   tool contact adds into f ; reactions at prescribed DOFs ;
                           v += dt/2 f/m ; history ; health ; next dt

A method's block loop is written from these (see `springs.run_block` and docs/engine.md).
Everything the next step reads is in E (see layout.ENGINE_FIELDS), so where a block ends never
changes the arithmetic. The kernels are compiled without fastmath: the per-node loops are memory
bound, and leaving out `contract`/`reassoc` keeps vectorised and remainder iterations
bit-identical. Per-node passes run as serial code over chunks of par[P_CHUNK] nodes, in a `prange`
over chunks for large scenes (par[P_PAR_MIN]); every chunk writes only its own nodes and every
global sum is a serial loop, so the result does not depend on the thread count.
SI units; in 2D masses, forces and energies are per unit width (kg/m, N/m, J/m).
"""

import math

import numpy as np
from numba import njit, prange

from cfrpcut.engine.layout import (
    H_EHM, H_NONFINITE, H_OK, H_PENETRATION, H_TIMESTEP, H_VELOCITY,
    I_FAIL, I_FAIL_NODE, I_FAIL_STEP, I_HEALTH_EVERY, I_HIST_EVERY, I_HIST_N, I_NPROJECTED,
    I_STARTED, I_STEP, I_STEP_END,
    O_ARTSTRESS, O_COHESIVE, O_DAMAGE, O_DT, O_ERODED, O_HOURGLASS, O_INTERNAL, O_PLASTIC,
    O_SELF_CONTACT, O_VISCOUS,
    P_CHUNK, P_DT_FIXED, P_DT_GROWTH, P_KT_RATIO, P_MASS_SCALE, P_MU, P_PAR_MIN, P_PEN_C, P_PEN_LIMIT,
    P_RAMP_TIME, P_SAFETY, P_V_LIMIT, P_ZETA,
    S_DT, S_E0, S_T_END, S_TIME, S_TOOL_DX, S_TOOL_DY, S_TOOL_X, S_TOOL_Y,
)
from cfrpcut.engine.tool_sdf import tool_sdf


# history row layout: see layout.HISTORY_COLUMNS (written in record_history in that order)


@njit(cache=True)
def tool_velocity(t, par, prog_t, prog_v):
    """Tool velocity at time t: the piecewise-linear program (prog_t (k,), prog_v (k, 2)),
    constant outside its knots, times the start ramp ½(1 − cos(π t / T_r)) for t < T_r.

    With a constant programmed speed V the ramp travels V·T_r/2 (T_r = 2·travel/V), with
    velocity and acceleration continuous at both ends (no impact at the start).
    """
    k = prog_t.shape[0]
    if t <= prog_t[0]:
        vx = prog_v[0, 0]
        vy = prog_v[0, 1]
    elif t >= prog_t[k - 1]:
        vx = prog_v[k - 1, 0]
        vy = prog_v[k - 1, 1]
    else:
        j = 0
        while prog_t[j + 1] <= t:
            j += 1
        w = (t - prog_t[j]) / (prog_t[j + 1] - prog_t[j])
        vx = (1.0 - w) * prog_v[j, 0] + w * prog_v[j + 1, 0]
        vy = (1.0 - w) * prog_v[j, 1] + w * prog_v[j + 1, 1]
    tr = par[P_RAMP_TIME]
    if tr > 0.0 and t < tr:
        s = 0.5 * (1.0 - math.cos(math.pi * t / tr))
        vx *= s
        vy *= s
    return vx, vy


@njit(cache=True)
def _kick_drift(E, lo, hi):
    """First half kick and drift (velocity Verlet) of nodes lo..hi-1; forces zeroed."""
    x, v, f, m = E[0], E[1], E[2], E[3]
    bc, bc_v = E[7], E[8]
    sc = E[22]
    dt = sc[S_DT]
    h = 0.5 * dt
    dim = x.shape[1]
    for i in range(lo, hi):
        for d in range(dim):
            if bc[i, d]:
                v[i, d] = bc_v[i, d]
            else:
                v[i, d] += h * f[i, d] / m[i]
            x[i, d] += dt * v[i, d]
            f[i, d] = 0.0


@njit(cache=True, parallel=True)
def _kick_drift_par(E, nchunk, chunk):
    n = E[0].shape[0]
    for c in prange(nchunk):
        _kick_drift(E, c * chunk, min(n, (c + 1) * chunk))


@njit(cache=True)
def _use_parallel(E):
    """Per-node passes go parallel (chunks of par[P_CHUNK] nodes) from par[P_PAR_MIN] nodes
    on: the parallel-region overhead (tens of µs, much more on a loaded machine) beats small
    scenes. The chunks run the serial code, so the result is the same either way.
    Returns (parallel?, chunk count, chunk size)."""
    n = E[0].shape[0]
    chunk = int(E[21][P_CHUNK])
    nchunk = (n + chunk - 1) // chunk
    return n >= E[21][P_PAR_MIN] and nchunk > 1, nchunk, chunk


@njit(cache=True)
def begin_step(E):
    """First half kick and drift (velocity Verlet), tool advance, forces zeroed."""
    prog_t, prog_v, par, sc, out = E[19], E[20], E[21], E[22], E[24]
    par_on, nchunk, chunk = _use_parallel(E)
    if par_on:
        _kick_drift_par(E, nchunk, chunk)
    else:
        _kick_drift(E, 0 * nchunk, E[0].shape[0])  # 0 * nchunk: see `tool_contact`
    dt = sc[S_DT]
    # midpoint rule for the tool displacement of this step
    vtx, vty = tool_velocity(sc[S_TIME] + 0.5 * dt, par, prog_t, prog_v)
    sc[S_TOOL_DX] = dt * vtx
    sc[S_TOOL_DY] = dt * vty
    sc[S_TOOL_X] += sc[S_TOOL_DX]
    sc[S_TOOL_Y] += sc[S_TOOL_DY]
    # the state is now at t_{n+1}: the contributor evaluates the forces of this step and time
    sc[S_TIME] += dt
    E[23][I_STEP] += 1
    out[O_DT] = np.inf


@njit(cache=True)
def _contact(E, first, lo, hi):
    """Penalty contact of every active node with the rigid tool, Coulomb friction (A8).

    Gap g = φ(x) − offset (offset: SPH half spacing, FE 0); penetration p = −g > 0.
    Normal: f_n = k p − 2ζ√(k m) v_n (clipped ≥ 0), k = c·m/dt² (so ω·dt = √c at any
    resolution and mass scaling). Tangential: elastic trial f_t ← f_t − k_t Δu_t with the
    slip increment Δu = dt·v_{n+½} − ΔX_tool (velocity relative to the tool), capped at μ f_n;
    the capped force is stored (no lag at a reversal); slip work = μ f_n (|trial| − μ f_n)/k_t.
    Adds the contact force to f, keeps it in fcon, and accumulates per node the tool work
    ½(f_old + f_new)·ΔX_tool, the friction slip work and the contact damping work.
    `first`: the initial evaluation (no increments). Nodes lo..hi-1.
    """
    x, v, f, m, offset, ehm, active = E[0], E[1], E[2], E[3], E[4], E[5], E[6]
    ft, fcon, pen, w_tool, w_fric, w_damp = E[9], E[10], E[11], E[12], E[14], E[15]
    geom, par, sc = E[18], E[21], E[22]
    dt = sc[S_DT]
    txp = sc[S_TOOL_X]
    typ = sc[S_TOOL_Y]
    if first:
        tdx = 0.0
        tdy = 0.0
    else:
        tdx = sc[S_TOOL_DX]
        tdy = sc[S_TOOL_DY]
    c = par[P_PEN_C]
    zeta = par[P_ZETA]
    mu = par[P_MU]
    ktr = par[P_KT_RATIO]
    inv_dt2 = 1.0 / (dt * dt)
    # the tool lies inside the box of its inner triangle grown by r: nodes outside it (grown by
    # their offset) cannot touch it, and skip the signed distance
    r = geom[0]
    bx0 = min(geom[1], geom[3], geom[5]) + txp - r
    bx1 = max(geom[1], geom[3], geom[5]) + txp + r
    by0 = min(geom[2], geom[4], geom[6]) + typ - r
    by1 = max(geom[2], geom[4], geom[6]) + typ + r
    for i in range(lo, hi):
        fox = fcon[i, 0]
        foy = fcon[i, 1]
        nfx = 0.0
        nfy = 0.0
        p = 0.0
        tx = 0.0
        ty = 0.0
        oi = offset[i]
        near = (bx0 - oi <= x[i, 0] <= bx1 + oi) and (by0 - oi <= x[i, 1] <= by1 + oi)
        if active[i] and near:
            phi, nx, ny = tool_sdf(x[i, 0], x[i, 1], txp, typ, geom)
            g = phi - offset[i]
            if g < 0.0:
                p = -g
                if ehm[i] == 1:
                    ehm[i] = 2  # sticky: an EHM node touched, even between health checks
                k = c * m[i] * inv_dt2
                kt = ktr * k
                if first:
                    dux = 0.0
                    duy = 0.0
                else:
                    dux = dt * v[i, 0] - tdx
                    duy = dt * v[i, 1] - tdy
                dun = dux * nx + duy * ny
                fe = k * p
                fn = fe
                if zeta > 0.0 and not first:
                    fn = fe - 2.0 * zeta * math.sqrt(k * m[i]) * dun / dt
                    if fn < 0.0:
                        fn = 0.0
                    w_damp[i] += -(fn - fe) * dun
                # stored tangential force, rotated onto the current tangent
                tx = ft[i, 0]
                ty = ft[i, 1]
                s = tx * nx + ty * ny
                tx -= s * nx
                ty -= s * ny
                dutx = dux - dun * nx
                duty = duy - dun * ny
                tx -= kt * dutx
                ty -= kt * duty
                tr = math.sqrt(tx * tx + ty * ty)
                cap = mu * fn
                if tr > cap:
                    scale = cap / tr
                    tx *= scale
                    ty *= scale
                    w_fric[i] += cap * (tr - cap) / kt
                nfx = fn * nx + tx
                nfy = fn * ny + ty
        ft[i, 0] = tx
        ft[i, 1] = ty
        pen[i] = p
        w_tool[i] += 0.5 * ((fox + nfx) * tdx + (foy + nfy) * tdy)
        fcon[i, 0] = nfx
        fcon[i, 1] = nfy
        f[i, 0] += nfx
        f[i, 1] += nfy


@njit(cache=True, parallel=True)
def _contact_par(E, first, nchunk, chunk):
    n = E[0].shape[0]
    for c in prange(nchunk):
        _contact(E, first, c * chunk, min(n, (c + 1) * chunk))


@njit(cache=True)
def tool_contact(E, first):
    """Tool contact of all nodes (see `_contact`)."""
    par_on, nchunk, chunk = _use_parallel(E)
    if par_on:
        _contact_par(E, first, nchunk, chunk)
    else:
        # `0 * nchunk`, not the constant 0: a literal argument makes Numba compile a separate
        # specialisation of the callee (Literal[int](0)) beside the int64 one of the chunks
        _contact(E, first, 0 * nchunk, E[0].shape[0])


@njit(cache=True)
def _react_kick(E, first, lo, hi):
    """Reactions R = −f at prescribed DOFs (their work ½(R_old + R_new)·Δx), second half kick."""
    v, f, m, bc, bc_v, w_bc, rbc = E[1], E[2], E[3], E[7], E[8], E[13], E[16]
    sc = E[22]
    dt = sc[S_DT]
    h = 0.5 * dt
    dim = v.shape[1]
    for i in range(lo, hi):
        for d in range(dim):
            if bc[i, d]:
                r = -f[i, d]
                if not first:
                    w_bc[i] += 0.5 * (rbc[i, d] + r) * dt * v[i, d]
                rbc[i, d] = r
                v[i, d] = bc_v[i, d]
            elif not first:
                v[i, d] += h * f[i, d] / m[i]


@njit(cache=True, parallel=True)
def _react_kick_par(E, first, nchunk, chunk):
    n = E[0].shape[0]
    for c in prange(nchunk):
        _react_kick(E, first, c * chunk, min(n, (c + 1) * chunk))


@njit(cache=True)
def _reactions_and_kick(E, first):
    par_on, nchunk, chunk = _use_parallel(E)
    if par_on:
        _react_kick_par(E, first, nchunk, chunk)
    else:
        _react_kick(E, first, 0 * nchunk, E[0].shape[0])  # 0 * nchunk: see `tool_contact`


@njit(cache=True)
def energy_sums(E):
    """Serial global sums: (KE, penalty energy, friction work, contact damping, tool work,
    BC work, Fx, Fy, Rx, Ry, max penetration, contact count). F = force on the tool."""
    v, m, ft, fcon, pen = E[1], E[3], E[9], E[10], E[11]
    w_tool, w_bc, w_fric, w_damp, rbc = E[12], E[13], E[14], E[15], E[16]
    par, sc = E[21], E[22]
    n, dim = v.shape
    dt = sc[S_DT]
    c = par[P_PEN_C]
    ktr = par[P_KT_RATIO]
    ke = 0.0
    epen = 0.0
    wf = 0.0
    wd = 0.0
    wt = 0.0
    wb = 0.0
    fx = 0.0
    fy = 0.0
    rx = 0.0
    ry = 0.0
    pmax = 0.0
    nc = 0
    for i in range(n):
        vv = 0.0
        for d in range(dim):
            vv += v[i, d] * v[i, d]
        ke += 0.5 * m[i] * vv
        if pen[i] > 0.0:
            k = c * m[i] / (dt * dt)
            epen += 0.5 * k * pen[i] * pen[i]
            if ktr > 0.0:
                epen += 0.5 * (ft[i, 0] * ft[i, 0] + ft[i, 1] * ft[i, 1]) / (ktr * k)
            nc += 1
            if pen[i] > pmax:
                pmax = pen[i]
        wf += w_fric[i]
        wd += w_damp[i]
        wt += w_tool[i]
        wb += w_bc[i]
        fx -= fcon[i, 0]
        fy -= fcon[i, 1]
        rx += rbc[i, 0]
        ry += rbc[i, 1]
    return ke, epen, wf, wd, wt, wb, fx, fy, rx, ry, pmax, nc


@njit(cache=True)
def energy_balance_sum(E):
    """KE + contributor terms (disjoint ones) + penalty + friction + damping − external work."""
    out = E[24]
    ke, epen, wf, wd, wt, wb, fx, fy, rx, ry, pmax, nc = energy_sums(E)
    contrib = (out[O_INTERNAL] + out[O_VISCOUS] + out[O_HOURGLASS] + out[O_ARTSTRESS]
               + out[O_COHESIVE] + out[O_ERODED] + out[O_SELF_CONTACT])
    return ke + contrib + epen + wf + wd - wt - wb


@njit(cache=True)
def record_history(E, hist):
    """Append one row (layout.HISTORY_COLUMNS) to the block's history buffer."""
    sc, isc, out = E[22], E[23], E[24]
    row = isc[I_HIST_N]
    if row >= hist.shape[0]:
        return
    ke, epen, wf, wd, wt, wb, fx, fy, rx, ry, pmax, nc = energy_sums(E)
    contrib = (out[O_INTERNAL] + out[O_VISCOUS] + out[O_HOURGLASS] + out[O_ARTSTRESS]
               + out[O_COHESIVE] + out[O_ERODED] + out[O_SELF_CONTACT])
    h = hist[row]
    h[0] = isc[I_STEP]
    h[1] = sc[S_TIME]
    h[2] = sc[S_DT]
    h[3] = sc[S_TOOL_X]
    h[4] = sc[S_TOOL_Y]
    h[5] = fx
    h[6] = fy
    h[7] = -fx      # Fc = -F.x
    h[8] = fy       # Ft = F.y
    h[9] = rx
    h[10] = ry
    h[11] = ke
    h[12] = out[O_INTERNAL]
    h[13] = out[O_PLASTIC]
    h[14] = out[O_VISCOUS]
    h[15] = out[O_HOURGLASS]
    h[16] = out[O_ARTSTRESS]
    h[17] = out[O_COHESIVE]
    h[18] = out[O_DAMAGE]
    h[19] = out[O_ERODED]
    h[20] = epen
    h[21] = wf
    h[22] = wd
    h[23] = wt
    h[24] = wb
    h[25] = ke + contrib + epen + wf + wd - wt - wb - sc[S_E0]
    h[26] = pmax
    h[27] = nc
    h[28] = out[O_SELF_CONTACT]
    isc[I_HIST_N] = row + 1


@njit(cache=True)
def health_check(E):
    """(code, node index) of the first failed check, (0, -1) if healthy. Compiled without
    fastmath so NaN/Inf tests are kept. Order: time step, non-finite, penetration, EHM, speed."""
    x, v, f, ehm, active, pen = E[0], E[1], E[2], E[5], E[6], E[11]
    par, sc = E[21], E[22]
    dt = sc[S_DT]
    if math.isnan(dt) or math.isinf(dt) or dt <= 0.0 or math.isnan(sc[S_TIME]):
        return H_TIMESTEP, -1
    n, dim = x.shape
    for i in range(n):
        for d in range(dim):
            if (math.isnan(x[i, d]) or math.isinf(x[i, d]) or math.isnan(v[i, d])
                    or math.isinf(v[i, d]) or math.isnan(f[i, d]) or math.isinf(f[i, d])):
                return H_NONFINITE, i
    plim = par[P_PEN_LIMIT]
    vlim2 = par[P_V_LIMIT] * par[P_V_LIMIT]
    for i in range(n):
        if not active[i]:
            continue
        if pen[i] > plim:
            return H_PENETRATION, i
        if ehm[i] == 2 or (ehm[i] and pen[i] > 0.0):
            return H_EHM, i
        vv = 0.0
        for d in range(dim):
            vv += v[i, d] * v[i, d]
        if vv > vlim2:
            return H_VELOCITY, i
    return H_OK, -1


@njit(cache=True)
def _next_dt(E, dt_old):
    par, out = E[21], E[24]
    if par[P_DT_FIXED] > 0.0:
        return par[P_DT_FIXED]
    dtn = par[P_SAFETY] * math.sqrt(par[P_MASS_SCALE]) * out[O_DT]
    if dt_old > 0.0:
        lim = dt_old * (1.0 + par[P_DT_GROWTH])
        if dtn > lim:
            dtn = lim
    return dtn


@njit(cache=True)
def start_prepare(E):
    """Before the initial contributor call: project nodes that start inside the tool onto its
    surface (offset included), zero the forces, dt = 0 for the contributor's first call."""
    x, f, offset, active = E[0], E[2], E[4], E[6]
    geom, sc, isc, out = E[18], E[22], E[23], E[24]
    n, dim = x.shape
    nproj = 0
    for i in range(n):
        for d in range(dim):
            f[i, d] = 0.0
        if active[i]:
            phi, nx, ny = tool_sdf(x[i, 0], x[i, 1], sc[S_TOOL_X], sc[S_TOOL_Y], geom)
            g = phi - offset[i]
            if g < 0.0:
                x[i, 0] -= g * nx
                x[i, 1] -= g * ny
                nproj += 1
    isc[I_NPROJECTED] = nproj
    sc[S_DT] = 0.0
    out[O_DT] = np.inf


@njit(cache=True)
def start_finish(E, hist):
    """After the initial contributor call: first dt, initial contact and reactions, the
    balance reference E0, history row of step 0."""
    sc, isc = E[22], E[23]
    sc[S_DT] = _next_dt(E, 0.0)
    # `first` from the state, not the constant True: a literal True/False argument makes
    # Numba compile every callee once per value (Literal[bool]), twice the compile time
    first = isc[I_STARTED] == 0        # True: the start is finished below
    tool_contact(E, first)
    _reactions_and_kick(E, first)
    sc[S_E0] = energy_balance_sum(E)
    isc[I_STARTED] = 1
    record_history(E, hist)


@njit(cache=True)
def finish_step(E, hist):
    """After the contributor: contact, reactions, second half kick, counters, history,
    in-block health check, next dt (all scheduled by step number)."""
    sc, isc = E[22], E[23]
    first = isc[I_STARTED] == 0        # False (a runtime value: see start_finish)
    tool_contact(E, first)
    _reactions_and_kick(E, first)
    dt = sc[S_DT]
    step = isc[I_STEP]
    if step % isc[I_HIST_EVERY] == 0:
        record_history(E, hist)
    he = isc[I_HEALTH_EVERY]
    if he > 0 and step % he == 0:
        code, node = health_check(E)
        if code != H_OK:
            isc[I_FAIL] = code
            isc[I_FAIL_NODE] = node
            isc[I_FAIL_STEP] = step
    sc[S_DT] = _next_dt(E, dt)


@njit(cache=True)
def should_stop(E):
    """Stop test, by step number / time / health flag (never by wall time)."""
    sc, isc = E[22], E[23]
    return (isc[I_STEP] >= isc[I_STEP_END] or sc[S_TIME] >= sc[S_T_END] or isc[I_FAIL] != 0)


@njit(cache=True)
def permute_nodes(E, perm):
    """Reorder every per-node engine array by `perm` (new[i] = old[perm[i]]), e.g. after a
    method's cell sort. The method permutes its own per-node arrays likewise."""
    E[0][:] = E[0][perm]
    E[1][:] = E[1][perm]
    E[2][:] = E[2][perm]
    E[3][:] = E[3][perm]
    E[4][:] = E[4][perm]
    E[5][:] = E[5][perm]
    E[6][:] = E[6][perm]
    E[7][:] = E[7][perm]
    E[8][:] = E[8][perm]
    E[9][:] = E[9][perm]
    E[10][:] = E[10][perm]
    E[11][:] = E[11][perm]
    E[12][:] = E[12][perm]
    E[13][:] = E[13][perm]
    E[14][:] = E[14][perm]
    E[15][:] = E[15][perm]
    E[16][:] = E[16][perm]
    E[17][:] = E[17][perm]


@njit(cache=True)
def mirror_ghosts(x, v, px, py, nx, ny, width, gx, gv, gsrc):
    """Mirror (symmetry-plane) hook for SPH ghosts: every node within `width` of the plane
    through (px, py) with unit normal (nx, ny) pointing into the material is reflected,
    x' = x − 2((x − p)·n) n, v' = v − 2(v·n) n. Writes gx, gv (capacity rows), gsrc (source
    index); returns the ghost count (capped at the capacity)."""
    n = x.shape[0]
    cap = gx.shape[0]
    ng = 0
    for i in range(n):
        dist = (x[i, 0] - px) * nx + (x[i, 1] - py) * ny
        if 0.0 <= dist < width and ng < cap:
            gx[ng, 0] = x[i, 0] - 2.0 * dist * nx
            gx[ng, 1] = x[i, 1] - 2.0 * dist * ny
            vn = v[i, 0] * nx + v[i, 1] * ny
            gv[ng, 0] = v[i, 0] - 2.0 * vn * nx
            gv[ng, 1] = v[i, 1] - 2.0 * vn * ny
            gsrc[ng] = i
            ng += 1
    return ng


@njit(cache=True)
def add_power(out, slot, prev, k, power, dt):
    """Trapezoidal energy accumulation for a contributor that computes powers (W/m):
    out[slot] += ½(prev[k] + power)·dt, then prev[k] = power. `prev` is one of the method's
    own arrays (so the checkpoint holds it); at the initial call (dt = 0) it only stores."""
    out[slot] += 0.5 * (prev[k] + power) * dt
    prev[k] = power
