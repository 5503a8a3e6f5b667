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

from numba import njit, prange

from cfrpcut.engine.kernels import begin_step, finish_step, should_stop, start_finish, start_prepare
from cfrpcut.engine.layout import (I_STARTED, I_STEP, O_ARTSTRESS, O_DAMAGE, O_DT, O_HOURGLASS,
                                   O_INTERNAL,
                                   O_PLASTIC, O_VISCOUS, S_DT, S_TIME)
from cfrpcut.materials.ehm import ehm_update_plane
from cfrpcut.materials.fibre import fibre_update_plane
from cfrpcut.materials.matrix import matrix_update_plane
from cfrpcut.materials.props import MAT_D
from cfrpcut.sph import equations as eq
from cfrpcut.sph.gradient import kinematics
from cfrpcut.sph.kernels import kernel_w
from cfrpcut.sph.neighbours import build_verlet, max_displacement
from cfrpcut.sph.timestep import stable_dt

#: the method's arrays, in the order of the data tuple
DATA_FIELDS = (
    "m_phys", "rho", "stress", "shat", "mstate", "fstate", "F", "F_old", "phase", "c",
    "lc", "gradv", "start", "nbr", "x_build", "fterm", "p_stress", "p_visc", "p_ts",
    "x_ref", "e_hg", "accel", "w_pl", "w_dmg", "props_fibre", "props_matrix", "props_ehm",
    "prm", "ist", "wacc", "r_old", "r_new", "vol", "bad", "e_hg0", "F_hg", "rho_scratch",
)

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
NPRM = 20

# ist: int64 counters
I_NNZ = 0          # pairs in the current lists
I_BUILDS = 1       # list builds so far
I_BAD = 2          # material points returned ok = False (det F <= 0), cumulative
NIST = 4

# wacc: cumulative work of the force parts and material dissipation (J/m)
W_STRESS = 0
W_VISC = 1
W_TS = 2
W_PLASTIC = 3
W_DAMAGE = 4
NWACC = 6


@njit(cache=True)
def maintain_lists(x, x_build, start, nbr, r_list, skin, ist, force):
    """Rebuild the CSR lists into the fixed-capacity arrays when forced or when a particle
    moved ≥ skin/2 since the last build. Raises when the capacity is exceeded."""
    if force or skin <= 0.0 or max_displacement(x, x_build) >= 0.5 * skin:
        s_new, n_new = build_verlet(x, r_list)
        nnz = s_new[s_new.shape[0] - 1]
        if nnz > nbr.shape[0]:
            raise RuntimeError("SPH neighbour list capacity exceeded (particles piled up)")
        start[:] = s_new
        nbr[:nnz] = n_new
        x_build[:, :] = x
        ist[I_NNZ] = nnz
        ist[I_BUILDS] += 1


@njit(cache=True)
def _material_point(i, F_old, F, stress, shat, mstate, fstate, phase, pf, pm, pe):
    """One particle's stress from its phase's shared kernel: (ok, Δw_p, Δw_damage) J/m³.
    A separate (serial) function: the kernels are inline="always", and inlining them into a
    parfor body trips Numba's array analysis (0.68), so the prange below calls this one."""
    ph = phase[i]
    if ph == 0:
        return matrix_update_plane(F_old[i], F[i], shat[i], mstate[i], pm, stress[i])
    if ph == 1:
        ok, dwd = fibre_update_plane(F[i], fstate[i], pf, stress[i])
        return ok, 0.0, dwd
    ok = ehm_update_plane(F[i], fstate[i], pe, stress[i])
    return ok, 0.0, 0.0


@njit(cache=True, parallel=True)
def material_update(F_old, F, stress, shat, mstate, fstate, phase, m, rho, pf, pm, pe,
                    w_pl, w_dmg, bad):
    """Stress of every particle from the shared kernels, by phase (independent per particle:
    prange without races). w_pl, w_dmg (n,): plastic and damage dissipation of this step per
    particle, J/m (density × current volume m/ρ); bad (n,) uint8: ok = False."""
    n = F.shape[0]
    for i in prange(n):
        ok, dwp, dwd = _material_point(i, F_old, F, stress, shat, mstate, fstate, phase, pf, pm, pe)
        vol = m[i] / rho[i]
        w_pl[i] = dwp * vol
        w_dmg[i] = dwd * vol
        bad[i] = 0 if ok else 1


@njit(cache=True, parallel=True)
def hourglass_dt(x, x_ref, m, rho, e_hg, start, nbr, h, kind, alpha_hg, cfl, work):
    """Stable step of the hourglass control's pair springs (s), min over particles.

    The control (equations.rhs, TENSILE_HOURGLASS) is a set of central springs of stiffness
    k_ij = α_hg Ē V_i V_j W_ij / h² (N/m per unit width). Their highest frequency is
    bounded (Gershgorin) by ω_i² ≤ 2 K_i / m_i, K_i = Σ_j k_ij, so central differences are
    stable for dt < √(2 m_i / K_i); the acoustic criterion (sph.timestep) does not see them.
    Returns cfl·√(2 m_i / K_i) minimised serially over particles (thread-independent);
    work (n,) scratch. 1e300 when no particle has a reference neighbour."""
    n = x.shape[0]
    r2max = 4.0 * h * h
    for i in prange(n):
        vi = m[i] / rho[i]
        kk = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            rx0 = x_ref[i, 0] - x_ref[j, 0]
            ry0 = x_ref[i, 1] - x_ref[j, 1]
            rr02 = rx0 * rx0 + ry0 * ry0
            if rr02 >= r2max:
                continue
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            r = math.sqrt(dx * dx + dy * dy)
            if r * r >= r2max:
                continue
            kk += alpha_hg * 0.5 * (e_hg[i] + e_hg[j]) * vi * (m[j] / rho[j]) \
                * kernel_w(kind, r, h) / (h * h)
        work[i] = cfl * math.sqrt(2.0 * m[i] / kk) if kk > 0.0 else 1e300
    dt = 1e300
    for i in range(n):
        if work[i] < dt:
            dt = work[i]
    return dt


@njit(cache=True)
def sph_rhs(x, v, f, active, step, t, dt, out, data):
    """The SPH contributor (module docstring): adds the SPH forces into f, keeps the energy
    terms in out, lowers out[O_DT] to the SPH stable step for the physical masses."""
    (m_phys, rho, stress, shat, mstate, fstate, F, F_old, phase, c,
     lc, gradv, start, nbr, x_build, fterm, p_stress, p_visc, p_ts,
     x_ref, e_hg, accel, w_pl, w_dmg, pf, pm, pe, prm, ist, wacc, r_old, r_new, vol, bad, e_hg0, F_hg, rho_scr) = data
    n = x.shape[0]
    h = prm[P_H]
    kind = int(prm[P_KIND])
    first = dt == 0.0 and ist[I_BUILDS] == 0
    builds = ist[I_BUILDS]
    maintain_lists(x, x_build, start, nbr, prm[P_R_LIST], prm[P_SKIN], ist, first)
    if ist[I_BUILDS] != builds and prm[P_HG_RESET] > 0.0:
        # reference update of the hourglass control at each list build: the pair error is
        # measured from the configuration of the last build (x_ref = x, F_hg = I), so it
        # stays the non-affine part of the recent motion instead of the accumulated drift
        # of the integrated F from the positions under very large strain (docs/sph.md)
        x_ref[:, :] = x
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
        F_old[:, :, :] = F
        eq.update_deformation(F, rho, gradv, dt)
        if prm[P_HG_RESET] > 0.0:
            rho_scr[:] = rho                   # update_deformation also updates a density
            eq.update_deformation(F_hg, rho_scr, gradv, dt)
        # 4. material update (shared kernels)
        material_update(F_old, F, stress, shat, mstate, fstate, phase, m_phys, rho, pf, pm, pe,
                        w_pl, w_dmg, bad)
        for i in range(n):                     # serial sums: thread-independent
            wacc[W_PLASTIC] += w_pl[i]
            wacc[W_DAMAGE] += w_dmg[i]
            ist[I_BAD] += bad[i]
            # the hourglass stiffness follows the damaged modulus (the caller's job,
            # equations.rhs): matrix (1 − D), fibre its weakest degraded direction (1 − d2)
            # — or, with P_HG_FAILED, none at all once the particle has failed (docs/sph.md)
            if phase[i] == 0:
                if mstate[i, 2] > 0.5:
                    e_hg[i] = 0.0 if prm[P_HG_FAILED] > 0.0 else e_hg0[i] * (1.0 - pm[MAT_D])
                else:
                    e_hg[i] = e_hg0[i]
            elif phase[i] == 1:
                if fstate[i, 0] > 0.5:
                    e_hg[i] = 0.0 if prm[P_HG_FAILED] > 0.0 else e_hg0[i] * (1.0 - prm[P_FIBRE_D2])
                else:
                    e_hg[i] = e_hg0[i]
    # 5. forces; the work of each part over the step, ½dt (f_n + f_{n+1})·v_{n+½}
    eq.term_work_rates(fterm, v, n, r_old)
    eq.rhs(x, v, m_phys, rho, stress, lc, gradv, c, start, nb, h, kind,
           prm[P_ALPHA], prm[P_BETA], prm[P_ETA], int(prm[P_AV_MODE]), int(prm[P_TC_MODE]),
           prm[P_TC_COEF], int(prm[P_TS_N]), prm[P_W_DP], x_ref,
           F_hg if prm[P_HG_RESET] > 0.0 else F, e_hg,
           f, fterm, p_stress, p_visc, p_ts)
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
    # 6. stable step for the physical masses (acceleration from the SPH forces)
    for i in range(n):
        accel[i, 0] = f[i, 0] / m_phys[i]
        accel[i, 1] = f[i, 1] / m_phys[i]
    dts = stable_dt(h, c, v, accel, prm[P_ALPHA], prm[P_BETA], prm[P_CFL], prm[P_CFL_A])
    if prm[P_HG_DT] > 0.0 and int(prm[P_TC_MODE]) == eq.TENSILE_HOURGLASS and prm[P_TC_COEF] > 0.0:
        dth = hourglass_dt(x, x_ref, m_phys, rho, e_hg, start, nb, h, kind, prm[P_TC_COEF],
                           prm[P_CFL], vol)       # vol: scratch (rewritten at the next step)
        if dth < dts:
            dts = dth
    if dts < out[O_DT]:
        out[O_DT] = dts


@njit(cache=True)
def run_block(E, data, n_steps, hist):
    """The SPH block loop (docs/engine.md): one force evaluation per step."""
    x, v, f, active, sc, isc, out = E[0], E[1], E[2], E[6], E[22], E[23], E[24]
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
