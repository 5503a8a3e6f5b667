"""The SPH contributor of the shared engine and its block loop (docs/engine.md "How a method
plugs in"; docs/sph.md "Cutting scene").

`sph_rhs(x, v, f, active, step, t, dt, out, data)` is one force evaluation at x_{n+1} with
the half-step velocities v_{n+½}:

  1. neighbour maintenance: Verlet lists of radius 2h + skin, rebuilt when a particle moved
     ≥ skin/2 since the last build (a function of the positions only: deterministic);
  2. kinematics: corrected kernel gradient L_i and ∇v_i (sph.gradient.kinematics);
  3. F ← ΔF F, ρ ← ρ/det ΔF (Hughes–Winget, sph.equations.update_deformation);
  4. material update per phase from the shared kernels (materials): matrix
     `matrix_update_plane(F_old, F_new, ...)` (J2 + Eq. 1 damage, unrotated frame), fibre
     `fibre_update_plane(F, ...)` (orthotropic total form, max-principal initiation, d1..d3),
     EHM `ehm_update_plane(F, ...)`; every phase takes its full stress from them;
  5. forces: stress divergence, Monaghan viscosity, tensile control (sph.equations.rhs);
  6. energies and the stable step.

Energies (docs/engine.md "Energies"): the work of each force part k over the velocity-Verlet
step is ½dt (f_k,n + f_k,n+1)·v_{n+½} (sph.equations.term_work_rates). Internal energy is
minus the work of the stress forces — which equals the stress power Σ V σ:∇v of the
same step by the pair identity of `equations.rhs` (p_stress) — viscous and artificial-stress
dissipation likewise minus the work of their forces (the tensile control's work goes to
the hourglass term for the pair-error control, to the artificial-stress term for Monaghan's). Plastic and damage dissipation
(informational, parts of the internal energy) are summed from the material kernels.

`data` is the tuple `state.data()` in the order of `DATA_FIELDS`; `prm` holds the numbers
(index constants below), `ist` int64 counters.
"""

import math

import numpy as np
from numba import njit, prange

from cfrpcut.engine.kernels import begin_step, finish_step, should_stop, start_finish, start_prepare
from cfrpcut.engine.layout import (I_STARTED, I_STEP, O_ARTSTRESS, O_DAMAGE, O_DT, O_HOURGLASS,
                                   O_ERODED, O_INTERNAL,
                                   O_PLASTIC, O_VISCOUS, S_DT, S_TIME, S_TOOL_X, S_TOOL_Y)
from cfrpcut.materials.ehm import ehm_update_plane
from cfrpcut.materials.fibre import fibre_update_plane
from cfrpcut.materials.matrix import flow_stress, matrix_update_plane
from cfrpcut.materials.props import MAT_D, MAT_G, MAT_K, ORTHO_Q0
from cfrpcut.materials.release import release_step
from cfrpcut.sph import equations as eq
from cfrpcut.sph.gradient import kinematics
from cfrpcut.sph.debris import remove_debris
from cfrpcut.sph.neighbours import build_verlet_within, carry_pair_state, max_displacement
from cfrpcut.sph.timestep import stable_dt

#: the method's arrays, in the order of the data tuple
DATA_FIELDS = (
    "m_phys", "rho", "stress", "shat", "mstate", "fstate", "F", "F_old", "phase", "c",
    "lc", "gradv", "start", "nbr", "x_build", "fterm", "p_stress", "p_visc", "p_ts",
    "x_ref", "e_hg", "accel", "w_pl", "w_dmg", "props_fibre", "props_matrix", "props_ehm",
    "prm", "ist", "wacc", "r_old", "r_new", "vol", "bad", "e_hg0", "F_hg", "rho_scratch",
    "hg_shape", "eps_pair", "eps_prev", "start_prev", "nbr_prev", "release", "removed",
)

(_I_PRM, _I_IST, _I_WACC, _I_START, _I_NBR, _I_REMOVED) = (
    DATA_FIELDS.index(k) for k in ("prm", "ist", "wacc", "start", "nbr", "removed"))
# steps between two debris searches: at the fragments' 50–100 m/s and a ≈ 40 ps step, 100
# steps are 0.2–0.4 µm of flight (docs/sph.md "Debris removal")
DEBRIS_EVERY_STEPS = 100

# prm: float64 parameters
P_H = 0            # smoothing length h, m
P_KIND = 1         # kernel id (sph.kernels)
P_LAM_FLOOR = 2    # eigenvalue floor of the correction matrix
P_ALPHA = 3        # Monaghan α
P_BETA = 4         # Monaghan β
P_ETA = 5          # Monaghan η (singularity guard, in units of h)
P_AV_MODE = 6      # eq.AV_APPROACHING / eq.AV_COMPRESSION
P_TC_MODE = 7      # eq.TENSILE_OFF / TENSILE_ARTIFICIAL_STRESS / TENSILE_HOURGLASS
P_TC_COEF = 8      # ε (artificial stress) or α_hg (hourglass)
P_TS_N = 9         # artificial-stress exponent n
P_W_DP = 10        # W(Δp, h), Δp the initial spacing
P_R_LIST = 11      # neighbour-list radius 2h + skin, m
P_SKIN = 12        # skin, m
P_CFL = 13         # acoustic CFL of sph.timestep.stable_dt (the engine's safety is 1)
P_CFL_A = 14       # force-criterion factor
P_FIBRE_D2 = 15    # fibre transverse damage d2 (scales the hourglass stiffness once damaged)
P_HG_RESET = 16    # > 0: the hourglass reference is updated at every list build
P_HG_DT = 17       # > 0: the stable step also bounds the hourglass springs (hourglass_dt)
P_HG_FAILED = 18   # > 0: no hourglass control on damaged (failed) particles (e_hg = 0)
P_HG_TANGENT = 19  # > 0: a matrix particle in plastic flow gets the tangent stiffness (hg_modulus)
P_HG_DIR = 20      # > 0: the springs use each particle's modulus along the pair (hg_shape)
P_AV_DIR = 21      # > 0: the viscosity's signal speed is the wave speed along the pair (hg_shape)
P_HG_PAIR = 22     # > 0: the hourglass pair errors are state per pair, carried across list builds
P_UNILATERAL = 23  # > 0: a damaged matrix particle keeps its full pressure in compression (_unilateral)
P_RELEASE_STEPS = 24  # 0: a damaged particle's degradation applies at once; n: it ramps in over n steps
P_DEBRIS = 25      # > 0: detached fragments are removed (sph.debris) every DEBRIS_EVERY_STEPS steps
NPRM = 26

# ist: int64 counters
I_NNZ = 0          # pairs in the current lists
I_BUILDS = 1       # list builds so far
I_BAD = 2          # material points returned ok = False (det F <= 0), cumulative
I_DEBRIS = 4       # particles removed as debris so far
I_FORCE_BUILD = 5  # > 0: rebuild the lists at the next step (debris removed)
NIST = 6

# wacc: cumulative work of the force parts and material dissipation (J/m)
W_STRESS = 0
W_VISC = 1
W_TS = 2
W_PLASTIC = 3
W_DAMAGE = 4
W_ERODED = 5       # kinetic energy of the particles removed as debris
NWACC = 6


@njit(cache=True)
def copy_rows(src, dst):
    """dst[:, :] = src for (n, 2) arrays, as a loop (see maintain_lists)."""
    for i in range(src.shape[0]):
        dst[i, 0] = src[i, 0]
        dst[i, 1] = src[i, 1]


@njit(cache=True)
def maintain_lists(x, x_build, start, nbr, r_list, skin, ist, force, removed):
    """Rebuild the CSR lists into the fixed-capacity arrays when forced or when a particle
    moved ≥ skin/2 since the last build, leaving out the removed particles. Raises when the
    capacity is exceeded."""
    if force or skin <= 0.0 or max_displacement(x, x_build) >= 0.5 * skin:
        s_new, n_new = build_verlet_within(x, r_list, ~removed)
        nnz = s_new[s_new.shape[0] - 1]
        if nnz > nbr.shape[0]:
            raise RuntimeError("SPH neighbour list capacity exceeded (particles piled up)")
        # element loops, not slice assignments: those compile Numba's shape-mismatch error
        # path with its string formatting, ~10 % of the cold compile of the block loop
        for k in range(s_new.shape[0]):
            start[k] = s_new[k]
        for k in range(nnz):
            nbr[k] = n_new[k]
        copy_rows(x, x_build)
        ist[I_NNZ] = nnz
        ist[I_BUILDS] += 1


@njit(cache=True)
def _material_point(ph, F_old, F, stress, shat, mstate, fstate, pf, pm, pe):
    """One particle's stress from its phase's shared kernel: (ok, Δw_p, Δw_damage) J/m³;
    ph its phase, the arrays its rows (F (2, 2), stress (6,), ...). Rows, not the particle
    index: the prange index is uint64 in the parallel body and int64 where Numba first types
    the loop, and an index argument compiled this (large) function twice.
    A separate (serial) function: the kernels are inline="always", and inlining them into a
    parfor body trips Numba's array analysis (0.68), so the prange below calls this one."""
    if ph == 0:
        return matrix_update_plane(F_old, F, shat, mstate, pm, stress)
    if ph == 1:
        ok, dwd = fibre_update_plane(F, fstate, pf, stress)
        return ok, 0.0, dwd
    ok = ehm_update_plane(F, fstate, pe, stress)
    return ok, 0.0, 0.0


@njit(cache=True)
def _ramp_in(ph, F, stress, mstate, fstate, pf, pm, r):
    """stress ← σ_d + r (σ_u − σ_d) for a damaged particle: σ_d the kernel's degraded stress
    (already in `stress`), σ_u the intact one at the same state — matrix σ_d / (1 − D) (the
    kernel scales the effective stress), fibre the kernel again with the intact stiffness
    (a copy of its state, marked failed so that the criterion is not tested again)."""
    if ph == 0:
        k = (1.0 + r * pm[MAT_D] / (1.0 - pm[MAT_D]))  # (1 − D(1 − r)) / (1 − D)
        for j in range(6):
            stress[j] *= k
        return
    st = fstate.copy()
    st[0] = 0.0
    st[1] = 1.0
    su = np.empty(6)
    fibre_update_plane(F, st, pf, su)
    for j in range(6):
        stress[j] += r * (su[j] - stress[j])


@njit(cache=True)
def _unilateral(stress, shat, pm, dwd):
    """A damaged matrix point under compression (p̂ = tr σ̂ / 3 < 0) keeps its whole pressure:
    σ = (1 − D) ŝ + p̂ I instead of (1 − D)(ŝ + p̂ I) (the hydrostatic part is the same in the
    rotated and the unrotated frame), and, in the step it is damaged, the volumetric energy
    D p̂²/2K is not dissipated. Returns the damage dissipation (J/m³). An experiment, off by
    default: Eq. 1 as the paper applies it degrades compression too (docs/sph.md "Collapsed
    particles")."""
    p = (shat[0] + shat[1] + shat[2]) / 3.0
    if p >= 0.0:
        return dwd
    for k in range(3):
        stress[k] += pm[MAT_D] * p
    if dwd > 0.0:
        dwd -= pm[MAT_D] * 0.5 * p * p / pm[MAT_K]
    return dwd


@njit(cache=True, parallel=True)
def material_update(F_old, F, stress, shat, mstate, fstate, phase, m, rho, pf, pm, pe,
                    w_pl, w_dmg, bad, release, n_release, unilateral):
    """Stress of every particle from the shared kernels, by phase (independent per particle:
    prange without races). w_pl, w_dmg (n,): plastic and damage dissipation of this step per
    particle, J/m (density × current volume m/ρ); bad (n,) uint8: ok = False.
    n_release > 0 (an experiment, off by default): the degradation of a damaged matrix or
    fibre particle ramps in over n_release steps from the step it is damaged (release (n,)
    falls from 1 by 1/n_release a step; `_ramp_in`); its damage dissipation stays booked at
    that step, as the kernel computes it. unilateral > 0 (an experiment, off by default): a
    damaged matrix particle keeps its pressure in compression (`_unilateral`)."""
    n = F.shape[0]
    for i in prange(n):
        ok, dwp, dwd = _material_point(phase[i], F_old[i], F[i], stress[i], shat[i], mstate[i],
                                       fstate[i], pf, pm, pe)
        ph = phase[i]
        if n_release > 0.0 and ok and release[i] > 0.0 and (
                (ph == 0 and mstate[i, 2] > 0.5) or (ph == 1 and fstate[i, 0] > 0.5)):
            r = release_step(release[i], n_release)
            release[i] = r
            if r > 0.0:
                _ramp_in(ph, F[i], stress[i], mstate[i], fstate[i], pf, pm, r)
        if unilateral > 0.0 and ok and ph == 0 and mstate[i, 2] > 0.5:
            dwd = _unilateral(stress[i], shat[i], pm, dwd)
        vol = m[i] / rho[i]
        w_pl[i] = dwp * vol
        w_dmg[i] = dwd * vol
        bad[i] = 0 if ok else 1


# forward-difference step of the hardening slope H = dσ_y/dε̄pl (the table is piecewise linear:
# the difference is the segment's slope, exact but within HARDENING_FD of a breakpoint)
HARDENING_FD = 1e-7


@njit(cache=True, inline="always")
def tangent_ratio(eps_pl, pm):
    """G_ep / G = H / (H + 3G) of the J2 matrix in plastic flow at ε̄pl: the elastoplastic
    tangent shear modulus over the elastic one, H = dσ_y/dε̄pl of the hardening table (0 beyond
    its last point). docs/sph.md "Hourglass control and viscosity that follow the material"."""
    H = (flow_stress(eps_pl + HARDENING_FD, pm) - flow_stress(eps_pl, pm)) / HARDENING_FD
    if H <= 0.0:
        return 0.0
    return H / (H + 3.0 * pm[MAT_G])


@njit(cache=True)
def hg_axes(phase, F, pf, pe, hg_shape):
    """The stiff axis of every fibre / EHM particle for the direction-aware springs: the
    material axis 1, a = R Q0 e1 with R the rotation of F = RU (the axis the fibre kernel's
    stress is built on, materials.fibre: G = R·Q0). Matrix rows are left as they are."""
    for i in range(phase.shape[0]):
        if phase[i] == 0:
            continue
        p = pf if phase[i] == 1 else pe
        cs, sn = eq.polar_rotation(F[i, 0, 0], F[i, 0, 1], F[i, 1, 0], F[i, 1, 1])
        a0x = p[ORTHO_Q0]
        a0y = p[ORTHO_Q0 + 3]
        hg_shape[i, eq.HG_AX] = cs * a0x - sn * a0y
        hg_shape[i, eq.HG_AY] = sn * a0x + cs * a0y


@njit(cache=True)
def hg_modulus(phase, mstate, fstate, w_pl, e_hg0, pm, prm, e_hg):
    """The hourglass stiffness e_hg (Pa) of every particle for the next force evaluation, from
    its state after this step's material update: the intact elastic modulus e_hg0 (the phase's
    P-wave modulus) while the particle responds elastically; for a matrix particle that flowed
    plastically in this step (w_pl > 0) and P_HG_TANGENT, e_hg0 · H/(H + 3G), the tangent; once
    failed (matrix `damaged`, fibre `damaged`) 0 with P_HG_FAILED, else the damaged modulus
    (matrix (1 − D), fibre (1 − d2)). EHM: e_hg0. Serial (cheap, thread-independent).
    docs/sph.md "Hourglass control and viscosity that follow the material"."""
    for i in range(phase.shape[0]):
        if phase[i] == 0:
            if mstate[i, 2] > 0.5:
                e_hg[i] = 0.0 if prm[P_HG_FAILED] > 0.0 else e_hg0[i] * (1.0 - pm[MAT_D])
            elif prm[P_HG_TANGENT] > 0.0 and w_pl[i] > 0.0:
                e_hg[i] = e_hg0[i] * tangent_ratio(mstate[i, 0], pm)
            else:
                e_hg[i] = e_hg0[i]
        elif phase[i] == 1:
            if fstate[i, 0] > 0.5:
                e_hg[i] = 0.0 if prm[P_HG_FAILED] > 0.0 else e_hg0[i] * (1.0 - prm[P_FIBRE_D2])
            else:
                e_hg[i] = e_hg0[i]


@njit(cache=True)
def hourglass_dt(m, k_hg, cfl):
    """Stable step of the hourglass control's pair springs (s), min over particles.

    The control (equations.rhs, TENSILE_HOURGLASS) is a set of central springs of stiffness
    k_ij = α_hg Ē V_i V_j W_ij / h² (N/m per unit width). Their highest frequency is
    bounded (Gershgorin) by ω_i² ≤ 2 K_i / m_i, K_i = Σ_j k_ij, so central differences are
    stable for dt < √(2 m_i / K_i); the acoustic criterion (sph.timestep) does not see them.
    k_hg (n,): K_i as `equations.rhs_dir` gathers it in its pair loop (the springs of that
    force evaluation: same positions, reference, moduli, volumes). Returns cfl·√(2 m_i / K_i)
    minimised serially over particles (thread-independent); 1e300 when no particle has a
    reference neighbour."""
    dt = 1e300
    for i in range(m.shape[0]):
        if k_hg[i] > 0.0:
            t = cfl * math.sqrt(2.0 * m[i] / k_hg[i])
            if t < dt:
                dt = t
    return dt


@njit(cache=True)
def sph_rhs(x, v, f, active, step, t, dt, out, data):
    """The SPH contributor (module docstring): adds the SPH forces into f, keeps the energy
    terms in out, lowers out[O_DT] to the SPH stable step for the physical masses."""
    (m_phys, rho, stress, shat, mstate, fstate, F, F_old, phase, c,
     lc, gradv, start, nbr, x_build, fterm, p_stress, p_visc, p_ts,
     x_ref, e_hg, accel, w_pl, w_dmg, pf, pm, pe, prm, ist, wacc, r_old, r_new, vol, bad, e_hg0, F_hg, rho_scr,
     hg_shape, eps_pair, eps_prev, start_prev, nbr_prev, release, removed) = data
    n = x.shape[0]
    h = prm[P_H]
    kind = int(prm[P_KIND])
    first = dt == 0.0 and ist[I_BUILDS] == 0
    force = first or ist[I_FORCE_BUILD] > 0
    ist[I_FORCE_BUILD] = 0
    builds = ist[I_BUILDS]
    pair = prm[P_HG_PAIR] > 0.0 and eps_pair.shape[0] > 0   # (0, 2) arrays when off
    if pair and (force or prm[P_SKIN] <= 0.0
                 or max_displacement(x, x_build) >= 0.5 * prm[P_SKIN]):
        # the lists are about to be rebuilt: keep the old ones and their pair errors
        for k in range(n + 1):
            start_prev[k] = start[k]
        for k in range(ist[I_NNZ]):
            nbr_prev[k] = nbr[k]
            eps_prev[k, 0] = eps_pair[k, 0]
            eps_prev[k, 1] = eps_pair[k, 1]
    maintain_lists(x, x_build, start, nbr, prm[P_R_LIST], prm[P_SKIN], ist, force, removed)
    if pair and ist[I_BUILDS] != builds:
        carry_pair_state(start_prev, nbr_prev, eps_prev, start, nbr, eps_pair)
    if ist[I_BUILDS] != builds and prm[P_HG_RESET] > 0.0 and not pair:
        # reference update of the hourglass control at each list build: the pair error is
        # measured from the configuration of the last build (x_ref = x, F_hg = I), so it
        # stays the non-affine part of the recent motion instead of the accumulated drift
        # of the integrated F from the positions under very large strain (docs/sph.md)
        copy_rows(x, x_ref)
        for i in range(n):
            F_hg[i, 0, 0] = 1.0
            F_hg[i, 0, 1] = 0.0
            F_hg[i, 1, 0] = 0.0
            F_hg[i, 1, 1] = 1.0
    nb = nbr[:ist[I_NNZ]]
    # 2. kinematics with the volumes V = m/ρ of the last step
    for i in range(n):
        vol[i] = m_phys[i] / rho[i]
    kinematics(x, v, vol, start, nb, h, kind, prm[P_LAM_FLOOR], lc, gradv)
    if dt > 0.0:
        # 3. deformation gradient and continuity density
        for i in range(n):                     # F_old = F (loops: see maintain_lists)
            F_old[i, 0, 0] = F[i, 0, 0]
            F_old[i, 0, 1] = F[i, 0, 1]
            F_old[i, 1, 0] = F[i, 1, 0]
            F_old[i, 1, 1] = F[i, 1, 1]
        eq.update_deformation(F, rho, gradv, dt)
        if pair:
            eq.advance_pair_errors(x, v, gradv, start, nb, dt, eps_pair)
        elif prm[P_HG_RESET] > 0.0:
            for i in range(n):                 # update_deformation also updates a density
                rho_scr[i] = rho[i]
            eq.update_deformation(F_hg, rho_scr, gradv, dt)
        # 4. material update (shared kernels)
        material_update(F_old, F, stress, shat, mstate, fstate, phase, m_phys, rho, pf, pm, pe,
                        w_pl, w_dmg, bad, release, prm[P_RELEASE_STEPS], prm[P_UNILATERAL])
        for i in range(n):                     # serial sums: thread-independent
            wacc[W_PLASTIC] += w_pl[i]
            wacc[W_DAMAGE] += w_dmg[i]
            ist[I_BAD] += bad[i]
        # the hourglass stiffness follows the particle's current response (the caller's job,
        # equations.rhs): elastic, tangent in plastic flow, none once failed (docs/sph.md)
        hg_modulus(phase, mstate, fstate, w_pl, e_hg0, pm, prm, e_hg)
        if prm[P_HG_DIR] > 0.0 or prm[P_AV_DIR] > 0.0:
            hg_axes(phase, F, pf, pe, hg_shape)
    # 5. forces; the work of each part over the step, ½dt (f_n + f_{n+1})·v_{n+½}
    eq.term_work_rates(fterm, v, n, r_old)
    F_ref = F_hg if prm[P_HG_RESET] > 0.0 else F
    hg_dir = prm[P_HG_DIR] > 0.0
    av_dir = prm[P_AV_DIR] > 0.0
    eq.rhs_dir(x, v, m_phys, rho, stress, lc, gradv, c, start, nb, h, kind,
               prm[P_ALPHA], prm[P_BETA], prm[P_ETA], int(prm[P_AV_MODE]), int(prm[P_TC_MODE]),
               prm[P_TC_COEF], int(prm[P_TS_N]), prm[P_W_DP], x_ref, F_ref, e_hg,
               hg_shape, hg_dir, av_dir, f, fterm, p_stress, p_visc, p_ts, vol, eps_pair)
    # (vol now holds K_i of the hourglass springs, for hourglass_dt below: scratch, rewritten
    # before the next step's kinematics)
    eq.term_work_rates(fterm, v, n, r_new)
    if dt > 0.0:
        wacc[W_STRESS] += 0.5 * dt * (r_old[0] + r_new[0])
        wacc[W_VISC] += 0.5 * dt * (r_old[1] + r_new[1])
        wacc[W_TS] += 0.5 * dt * (r_old[2] + r_new[2])
    out[O_INTERNAL] = -wacc[W_STRESS]
    out[O_VISCOUS] = -wacc[W_VISC]
    if int(prm[P_TC_MODE]) == eq.TENSILE_HOURGLASS:
        out[O_HOURGLASS] = -wacc[W_TS]
    else:
        out[O_ARTSTRESS] = -wacc[W_TS]
    out[O_PLASTIC] = wacc[W_PLASTIC]
    out[O_DAMAGE] = wacc[W_DAMAGE]
    out[O_ERODED] = wacc[W_ERODED]
    # 6. stable step for the physical masses (acceleration from the SPH forces)
    for i in range(n):
        accel[i, 0] = f[i, 0] / m_phys[i]
        accel[i, 1] = f[i, 1] / m_phys[i]
    dts = stable_dt(h, c, v, accel, prm[P_ALPHA], prm[P_BETA], prm[P_CFL], prm[P_CFL_A])
    if prm[P_HG_DT] > 0.0 and int(prm[P_TC_MODE]) == eq.TENSILE_HOURGLASS and prm[P_TC_COEF] > 0.0:
        dth = hourglass_dt(m_phys, vol, prm[P_CFL])
        if dth < dts:
            dts = dth
    if dts < out[O_DT]:
        out[O_DT] = dts


@njit(cache=True)
def run_block(E, data, n_steps, hist):
    """The SPH block loop (docs/engine.md): one force evaluation per step."""
    x, v, f, active, sc, isc, out = E[0], E[1], E[2], E[6], E[22], E[23], E[24]
    prm, ist, wacc = data[_I_PRM], data[_I_IST], data[_I_WACC]
    start, nbr, removed = data[_I_START], data[_I_NBR], data[_I_REMOVED]
    if isc[I_STARTED] == 0:
        start_prepare(E)
        sph_rhs(x, v, f, active, isc[I_STEP], sc[S_TIME], sc[S_DT], out, data)
        start_finish(E, hist)
    done = 0
    while done < n_steps and not should_stop(E):
        begin_step(E)
        sph_rhs(x, v, f, active, isc[I_STEP], sc[S_TIME], sc[S_DT], out, data)
        finish_step(E, hist)
        done += 1
        if prm[P_DEBRIS] > 0.0 and isc[I_STEP] % DEBRIS_EVERY_STEPS == 0:
            count, ke = remove_debris(x, v, E[3], E[7], active, start, nbr, removed, 2.0 * prm[P_H],
                                      E[18], sc[S_TOOL_X], sc[S_TOOL_Y], 2.0 * prm[P_H])
            if count > 0:
                ist[I_DEBRIS] += count
                ist[I_FORCE_BUILD] = 1
                wacc[W_ERODED] += ke
                out[O_ERODED] = wacc[W_ERODED]
    return done


@njit(cache=True)
def von_mises_2d(stress, out):
    """von Mises stress of Voigt (n, 6) tensors (tensor shear), Pa, into out (n,)."""
    for i in range(stress.shape[0]):
        s0 = stress[i, 0]
        s1 = stress[i, 1]
        s2 = stress[i, 2]
        t3 = stress[i, 3]
        t4 = stress[i, 4]
        t5 = stress[i, 5]
        out[i] = math.sqrt(0.5 * ((s0 - s1) ** 2 + (s1 - s2) ** 2 + (s2 - s0) ** 2)
                           + 3.0 * (t3 * t3 + t4 * t4 + t5 * t5))
