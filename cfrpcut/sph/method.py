"""The 2D SPH method end to end: particles → engine state → run → HDF5 result
(docs/sph.md "Cutting scene").

Python API (also for custom scenes and the tests):

    params = SphParams.from_case(case)
    particles = scene_particles(scene, ...)          # or your own `Particles`
    state = sph_state(particles, props, params, engine_config, geom_m=..., tool_start_m=...)
    run(state, step.run_block, t_end=...)            # cfrpcut.engine.driver.run
    run_sph(case, writer, progress=None)             # the whole cutting case, into a ResultWriter

SI inside; the scene is in µm and converted here (× 1e-6). Forces per unit width N/m in the
engine, N/mm (× 1e-3) in /history; energies J/m (`_J_per_m`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from cfrpcut.engine import layout as L
from cfrpcut.engine.recording import drive_to_writer, finish_summary
from cfrpcut.engine.state import EngineConfig, EngineState, make_state
from cfrpcut.sph import equations as eq
from cfrpcut.sph import step as S
from cfrpcut.sph.gradient import LAMBDA_FLOOR
from cfrpcut.sph.kernels import CUBIC_SPLINE, SUPPORT, WENDLAND_C2, kernel_w
from cfrpcut.sph.neighbours import build_verlet
from cfrpcut.sph.particles import EHM, FIBRE, MATRIX, Particles, scene_particles
from cfrpcut.sph.timestep import CFL_ACCEL

PROVENANCE_EHM = "EHM zone as SPH particles with EHM properties"

# Monaghan's η: μ_ij = h v·x / (r² + η²h²), the usual 0.1 (guards r → 0)
AV_ETA = 0.1
# artificial-stress exponent n of (W_ij/W(Δp))^n: Monaghan (2000), Gray et al. (2001) use 4
TS_EXPONENT = 4
# neighbour-list capacity: this many times the pairs of the initial lattice (a chip
# compressed to twice the density would have twice the pairs; beyond 3 the run stops with
# an error rather than writing out of bounds)
NBR_CAPACITY_FACTOR = 3.0
# `method.tensile_control: true` switches on the SPH core's default control, the pair-error
# (hourglass) force (Ganzenmüller 2015, sph.equations.TENSILE_HOURGLASS) with the α_hg that
# docs/sph.md verified on the tension plate (1; 0.1 does not stabilise it), its pair springs
# normalised by h² (bounded stiffness), reference updated at each list build, stiffness scaled
# by damage and switched off on failed particles, and the springs in the stable step (sph.step;
# docs/sph.md "Tensile control in cutting: root cause and fix"). Options measured in docs/sph.md
# "Hourglass control and viscosity that follow the material": a spring modulus following the
# matrix tangent or each particle's modulus along the pair (both off: neither lowered the
# control's share), the viscosity's signal speed along the pair (on). The control still raises
# Fc well above the control-off run.
HOURGLASS_ALPHA = 1.0  # the default of `method.hourglass_alpha` (config), for the Python API


@dataclass
class SphParams:
    """Numbers of the SPH method (SI). tc_mode: eq.TENSILE_*; av_mode: eq.AV_*."""

    spacing_m: float
    h_factor: float = 1.3
    kernel: int = WENDLAND_C2
    alpha: float = 0.1
    beta: float = 0.0
    eta: float = AV_ETA
    av_mode: int = eq.AV_COMPRESSION
    tc_mode: int = eq.TENSILE_ARTIFICIAL_STRESS
    tc_coef: float = 0.3
    ts_n: int = TS_EXPONENT
    skin_factor: float = 0.2
    cfl: float = 0.3
    cfl_a: float = CFL_ACCEL
    lam_floor: float = LAMBDA_FLOOR
    hg_reference_update: bool = True
    hg_dt: bool = True
    hg_off_failed: bool = True
    hg_plastic_tangent: bool = False  # matrix in plastic flow: spring modulus × H/(H + 3G)
    hg_directional: bool = False      # spring modulus n⊗n:C:n⊗n along the pair (fibre, EHM)
    av_directional: bool = True       # viscosity signal speed along the pair, c √φ(n)
    hg_pair_state: bool = False       # pair errors carried per pair across list builds
    damage_unilateral: bool = False   # damaged matrix keeps its full pressure in compression (step._unilateral)

    @property
    def h(self) -> float:
        return self.h_factor * self.spacing_m

    @classmethod
    def from_case(cls, case) -> "SphParams":
        m = case.method
        return cls(
            spacing_m=m.spacing_um * 1e-6, h_factor=m.h_factor,
            kernel=WENDLAND_C2 if m.kernel == "wendland_c2" else CUBIC_SPLINE,
            alpha=m.av_alpha, beta=m.av_beta,
            av_mode=eq.AV_COMPRESSION if m.av_compression_only else eq.AV_APPROACHING,
            tc_mode=eq.TENSILE_HOURGLASS if m.tensile_control else eq.TENSILE_OFF,
            tc_coef=m.hourglass_alpha if m.tensile_control else 0.0,
            skin_factor=m.skin_factor, cfl=m.cfl)

    def prm(self) -> np.ndarray:
        p = np.zeros(S.NPRM)
        h = self.h
        skin = self.skin_factor * SUPPORT * h
        p[S.P_H] = h
        p[S.P_KIND] = self.kernel
        p[S.P_LAM_FLOOR] = self.lam_floor
        p[S.P_ALPHA] = self.alpha
        p[S.P_BETA] = self.beta
        p[S.P_ETA] = self.eta
        p[S.P_AV_MODE] = self.av_mode
        p[S.P_TC_MODE] = self.tc_mode
        p[S.P_TC_COEF] = self.tc_coef
        p[S.P_TS_N] = self.ts_n
        p[S.P_W_DP] = kernel_w(self.kernel, self.spacing_m, h)
        p[S.P_R_LIST] = SUPPORT * h + skin
        p[S.P_SKIN] = skin
        p[S.P_CFL] = self.cfl
        p[S.P_CFL_A] = self.cfl_a
        p[S.P_HG_RESET] = 1.0 if self.hg_reference_update else 0.0
        p[S.P_HG_DT] = 1.0 if self.hg_dt else 0.0
        p[S.P_HG_FAILED] = 1.0 if self.hg_off_failed else 0.0
        p[S.P_HG_TANGENT] = 1.0 if self.hg_plastic_tangent else 0.0
        p[S.P_HG_DIR] = 1.0 if self.hg_directional else 0.0
        p[S.P_AV_DIR] = 1.0 if self.av_directional else 0.0
        p[S.P_HG_PAIR] = 1.0 if self.hg_pair_state else 0.0
        p[S.P_UNILATERAL] = 1.0 if self.damage_unilateral else 0.0
        return p


def phase_moduli(props: dict) -> dict:
    """Largest P-wave modulus (Pa) of each phase's intact law (bounds the stable step)."""
    from cfrpcut.materials import props as P
    return {MATRIX: P.matrix_p_wave_modulus(props["matrix"]),
            FIBRE: P.orthotropic_p_wave_modulus(props["fibre"]),
            EHM: P.orthotropic_p_wave_modulus(props["ehm"])}


def hg_shape_rows(phase: np.ndarray, props: dict, moduli: dict) -> np.ndarray:
    """hg_shape (n, 5) at F = I (equations.HG_*): the stiff axis a and the factors of the
    longitudinal modulus along n, n⊗n : C : n⊗n = C11 c⁴ + 2(C12 + 2 C66) c²s² + C22 s⁴ in the
    material axes (c = n·a), over the phase's e_hg0 (its largest P-wave modulus, so φ ≤ 1).
    Matrix: isotropic, φ = 1 (factors 1, 2, 1)."""
    from cfrpcut.materials import props as P
    out = np.zeros((phase.shape[0], eq.HG_NSHAPE))
    out[:, eq.HG_AX] = 1.0
    out[:, eq.HG_A] = 1.0
    out[:, eq.HG_B] = 2.0
    out[:, eq.HG_D] = 1.0
    for ph, key in ((FIBRE, "fibre"), (EHM, "ehm")):
        pr = props[key]
        c = pr[P.ORTHO_C0:P.ORTHO_C0 + 9]          # C11 C22 C33 C12 C23 C13 C66(xy) C44 C55
        e0 = moduli[ph]
        sel = phase == ph
        out[sel, eq.HG_AX] = pr[P.ORTHO_Q0]          # material axis 1: Q0 e1
        out[sel, eq.HG_AY] = pr[P.ORTHO_Q0 + 3]
        out[sel, eq.HG_A] = c[0] / e0
        out[sel, eq.HG_B] = 2.0 * (c[3] + 2.0 * c[6]) / e0
        out[sel, eq.HG_D] = c[1] / e0
    return out


def method_arrays(p: Particles, props: dict, params: SphParams, fibre_d2: float = 0.8,
                  release_steps: int = 0, remove_debris: bool = False) -> dict:
    """The ordered dict of the SPH arrays (step.DATA_FIELDS order). release_steps: a damaged
    particle's degradation ramps in over that many steps (0: at once; `step.material_update`).
    remove_debris: detached fragments are removed (`sph.debris`)."""
    from cfrpcut.materials import props as P
    n = p.n
    mod = phase_moduli(props)
    M = np.array([mod[int(k)] for k in p.phase])
    prm = params.prm()
    start, nbr0 = build_verlet(p.x, prm[S.P_R_LIST])
    cap = int(NBR_CAPACITY_FACTOR * nbr0.shape[0]) + 64
    eye = np.zeros((n, 2, 2))
    eye[:, 0, 0] = 1.0
    eye[:, 1, 1] = 1.0
    d = dict(
        m_phys=p.mass.copy(), rho=p.rho0.copy(), stress=np.zeros((n, 6)), shat=np.zeros((n, 6)),
        mstate=np.zeros((n, P.MAT_NSTATE)), fstate=np.zeros((n, P.ORTHO_NSTATE)),
        F=eye.copy(), F_old=eye.copy(), phase=p.phase.astype(np.int64), c=np.sqrt(M / p.rho0),
        lc=np.zeros((n, 2, 2)), gradv=np.zeros((n, 2, 2)), start=np.zeros(n + 1, np.int64),
        nbr=np.zeros(cap, np.int64), x_build=p.x.copy(), fterm=np.zeros((n, 6)),
        p_stress=np.zeros(n), p_visc=np.zeros(n), p_ts=np.zeros(n), x_ref=p.x.copy(),
        e_hg=M.copy(), accel=np.zeros((n, 2)), w_pl=np.zeros(n), w_dmg=np.zeros(n),
        props_fibre=np.ascontiguousarray(props["fibre"], np.float64),
        props_matrix=np.ascontiguousarray(props["matrix"], np.float64),
        props_ehm=np.ascontiguousarray(props["ehm"], np.float64),
        prm=prm, ist=np.zeros(S.NIST, np.int64), wacc=np.zeros(S.NWACC), r_old=np.zeros(3),
        r_new=np.zeros(3), vol=np.zeros(n), bad=np.zeros(n, np.uint8), e_hg0=M.copy(), F_hg=eye.copy(), rho_scratch=p.rho0.copy(),
        hg_shape=hg_shape_rows(p.phase.astype(np.int64), props, mod),
        eps_pair=np.zeros((cap if params.hg_pair_state else 0, 2)),
        eps_prev=np.zeros((cap if params.hg_pair_state else 0, 2)),
        start_prev=np.zeros(n + 1, np.int64),
        nbr_prev=np.zeros(cap if params.hg_pair_state else 0, np.int64),
        release=np.ones(n), removed=np.zeros(n, np.bool_),
    )
    d["prm"][S.P_FIBRE_D2] = fibre_d2
    d["prm"][S.P_RELEASE_STEPS] = float(release_steps)
    d["prm"][S.P_DEBRIS] = 1.0 if remove_debris else 0.0
    assert tuple(d) == S.DATA_FIELDS
    return d


def sph_state(p: Particles, props: dict, params: SphParams, config: EngineConfig, *,
              geom_m, tool_start_m, fibre_d2: float = 0.8, release_steps: int = 0,
              remove_debris: bool = False) -> EngineState:
    """Engine state of an SPH scene: particles, materials, the rigid tool (SI).
    fibre_d2: the fibre's transverse damage (scales its hourglass stiffness once damaged);
    release_steps and remove_debris as in `method_arrays`."""
    return make_state(p.x, p.mass, geom_m, tool_start_m, config, offset=p.offset, ehm=p.ehm,
                      fixed=p.fixed, method=method_arrays(p, props, params, fibre_d2, release_steps,
                                                          remove_debris))


def engine_config(case, spacing_m: float, c_max: float = 1e3) -> EngineConfig:
    """The case's engine numbers (docs/engine.md table). safety = 1: sph.timestep.stable_dt
    already applies the method's cfl. Health: penetration beyond half a spacing, and a
    particle faster than c_max (the fastest wave speed of the materials: a continuum
    particle outrunning every wave means the discretisation has failed; the instantaneous
    fibre degradation releases stress waves that throw particles at a few hundred m/s, so
    the engine's default 1 km/s is too tight for brittle failure at GPa stresses)."""
    c = case.contact
    return EngineConfig(
        mass_scale=case.time_scaling.mass_factor,
        cutting_speed_m_per_s=case.cut.speed_mm_per_min / 6e4,
        speed_scale=case.time_scaling.speed_factor,
        safety=1.0, penalty_c=c.penalty_factor, friction_mu=c.friction,
        tangential_ratio=c.tangential_penalty_factor / c.penalty_factor,
        ramp_travel_m=case.cut.ramp_um * 1e-6,
        pen_limit_m=0.5 * spacing_m, v_limit_m_per_s=c_max,
        history_every=case.output.history_interval_steps, health_every=200)


def travel_time(travel_m: float, ramp_m: float, speed: float) -> float:
    """Time for the tool to travel `travel_m` with the engine's cosine ramp over `ramp_m`
    (T_r = 2 d/V, then constant V)."""
    if ramp_m <= 0.0:
        return travel_m / speed
    if travel_m <= ramp_m:  # inside the ramp: solve x(t) = V(t − T_r/π sin(π t/T_r))/2
        tr = 2.0 * ramp_m / speed
        lo, hi = 0.0, tr
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            x = 0.5 * speed * (mid - tr / math.pi * math.sin(math.pi * mid / tr))
            lo, hi = (mid, hi) if x < travel_m else (lo, mid)
        return 0.5 * (lo + hi)
    return 2.0 * ramp_m / speed + (travel_m - ramp_m) / speed


@dataclass
class SphModel:
    state: EngineState
    particles: Particles
    params: SphParams
    scene: object
    t_end: float
    build_s: float


def build_model(case, scene=None) -> SphModel:
    """Particles, materials and engine state of a 2D SPH cutting case."""
    from cfrpcut.materials.props import props_from_config
    from cfrpcut.scene.tool import tool_geometry
    from cfrpcut.scene.zones import build_scene

    t0 = time.perf_counter()
    if case.dimension != 2:
        raise ValueError(f"dimension = {case.dimension}: the SPH method runs 2D scenes only for now")
    scene = build_scene(case) if scene is None else scene
    mat = case.materials
    part = scene_particles(scene, spacing_um=case.method.spacing_um,
                           fixed_layers=case.method.fixed_layers,
                           densities={"matrix": mat.matrix.density_kg_per_m3,
                                      "fibre": mat.fibre.density_kg_per_m3,
                                      "ehm": mat.ehm.density_kg_per_m3})
    theta = float(case.workpiece.fibre_orientation_deg)
    props = props_from_config(mat, case.damage.sph, mode="sph", fibre_angle_deg=theta)
    params = SphParams.from_case(case)
    c_max = float(np.max(np.sqrt(np.array(list(phase_moduli(props).values()))
                                 / min(mat.matrix.density_kg_per_m3, mat.fibre.density_kg_per_m3,
                                       mat.ehm.density_kg_per_m3))))
    cfg = engine_config(case, params.spacing_m, c_max)
    t = scene.tool
    geom = tool_geometry(t.edge_radius * 1e-6, t.rake_deg, t.clearance_deg,
                         t.rake_length * 1e-6, t.flank_length * 1e-6)
    start = np.array(scene.tool_start_um) * 1e-6
    state = sph_state(part, props, params, cfg, geom_m=geom, tool_start_m=start,
                      fibre_d2=case.damage.sph.d2, release_steps=case.damage.sph.release_steps,
                      remove_debris=case.damage.sph.remove_debris)
    t_end = travel_time(scene.tool_travel_um * 1e-6, case.cut.ramp_um * 1e-6, cfg.scaled_speed)
    return SphModel(state, part, params, scene, t_end, time.perf_counter() - t0)


# ------------------------------------------------------------------------------ output
# A particle compressed below half its start volume. Not a physical state of the epoxy
# (K = 4.9 GPa: half its volume would take GPa pressures). In the cutting runs it marks
# particles crushed under the edge (failed matrix, at 0°), whose volume m/ρ, and with it their
# share of every pair force, goes to ~0 (docs/sph.md "Collapsed particles").
COLLAPSED_VOLUME_RATIO = 0.5


def volume_health(F: np.ndarray, removed: np.ndarray) -> dict:
    """`min_volume_ratio`: the smallest det F (= V/V₀ = ρ₀/ρ, continuity density) over the
    particles not removed; `n_collapsed_particles`: how many are below COLLAPSED_VOLUME_RATIO
    (inverted ones, det F ≤ 0, included)."""
    det = F[:, 0, 0] * F[:, 1, 1] - F[:, 0, 1] * F[:, 1, 0]
    det = det[~removed]
    return {"min_volume_ratio": float(det.min()) if det.size else float("nan"),
            "n_collapsed_particles": int(np.count_nonzero(det < COLLAPSED_VOLUME_RATIO))}


def frame_of(state: EngineState) -> dict:
    """One /frames entry: positions, velocities, phase, damage, eps_pl, von Mises, alive (not
    removed as debris)."""
    md = state.method
    phase = md["phase"]
    damage = np.where(phase == MATRIX, md["mstate"][:, 2], md["fstate"][:, 0])
    vm = np.zeros(state.n_nodes)
    S.von_mises_2d(md["stress"], vm)
    return {
        "time_s": state.time, "step": state.step,
        "tool_x_m": float(state.sc[L.S_TOOL_X]), "tool_y_m": float(state.sc[L.S_TOOL_Y]),
        "position_m": state.x.copy(), "velocity_m_per_s": state.v.copy(),
        "phase": phase.astype(np.int8), "damage": damage.astype(np.float64),
        "eps_pl": np.where(phase == MATRIX, md["mstate"][:, 0], 0.0),
        "von_mises_Pa": vm, "alive": ~md["removed"],
    }


def summarise(case, model: SphModel, hist: dict, timing: dict) -> dict:
    """/summary: steady statistics, quasi-static flags, energy residual, size, timing."""
    st = model.state
    scene = model.scene
    out = {"solver": "sph", "complete_physics": True, "method": "sph",
           "n_nodes": st.n_nodes, **model.particles.counts(), "n_steps": st.step,
           "mean_neighbours": float(st.method["ist"][S.I_NNZ]) / st.n_nodes,
           "neighbour_builds": int(st.method["ist"][S.I_BUILDS]),
           "bad_material_points": int(st.method["ist"][S.I_BAD]),
           **volume_health(st.method["F"], st.method["removed"]),
           "n_debris_removed": int(st.method["ist"][S.I_DEBRIS]),
           "n_projected": st.n_projected,
           "tool_speed_m_per_s": case.tool_speed_m_per_s,
           "scaled_speed_m_per_s": case.scaled_speed_m_per_s,
           "inertial_stress_ratio": case.inertial_stress_ratio,
           "spacing_um": case.method.spacing_um, "h_um": model.params.h * 1e6,
           "max_penetration_m": float(np.max(hist["max_penetration_m"])) if hist["time_s"].size else 0.0,
           **timing}
    from cfrpcut.analysis.monitor import force_and_energy_summary
    out.update(force_and_energy_summary(case, scene, hist))
    return out


def run_sph(case, writer, progress=None, scene=None, checkpoint=None) -> dict:
    """Run the 2D SPH cutting case into an open `ResultWriter`: history, frames, summary.

    progress(done_fraction, state) is called after every block (optional). Returns the
    summary dict (also set on the writer). A failed health check ends the run at the last
    good state, which is still written (history, a last frame); the summary then has
    `complete_physics = False` and `health_failure` (the one-line diagnosis).
    checkpoint: an optional `cfrpcut.checkpoint.Checkpointer` (checkpoints, resume, signals)."""
    t0 = time.perf_counter()
    from cfrpcut.analysis.monitor import for_run, run_measures, sph_monitor
    model = build_model(case, scene)
    st = model.state
    mon, rule, stop = for_run(case, model.scene, lambda: sph_monitor(model.scene))
    r = drive_to_writer(st, S.run_block, t_end=model.t_end,
                        n_frames=max(int(case.output.n_frames), 0), writer=writer,
                        frame=lambda: frame_of(st), progress=progress, checkpoint=checkpoint,
                        monitor=mon, stop=stop)
    h, failure, t_end = r["history"], r["failure"], model.t_end
    timing = {"compile_and_first_step_s": r["compile_s"], "run_time_s": r["run_s"],
              "wall_time_s": time.perf_counter() - t0, "build_time_s": model.build_s,
              "particle_steps_per_s": st.n_nodes * st.step / max(r["run_s"], 1e-9)}
    summary = finish_summary(summarise(case, model, h, timing), failure, t_end)
    summary.update(run_measures(mon, h, rule, r["stopped"], case.cut.stop_when_steady))
    writer.set_summary(summary)
    writer.update_provenance(ehm_zone=PROVENANCE_EHM, sph_params=asdict(model.params),
                             steps=st.step, wall_time_s=timing["wall_time_s"])
    return summary
