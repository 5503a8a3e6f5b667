"""Custom 2D SPH scenes from Python (docs/sph.md "Custom scenes (Python API)").

A thin layer over the method's own functions — `method.method_arrays` (the SPH arrays),
`engine.state.make_state` (the engine state), `step.run_block` (one force evaluation per
step), `engine.driver.run` (blocks, health checks) — for scenes the cutting configs do not
describe: verification blocks, pulses, platens, a tool over a custom workpiece. SI throughout
(m, kg/m per unit width, Pa, s); stresses are Voigt (xx, yy, zz, xy, yz, xz), tension positive.

Example (runs: a matrix block squeezed by a platen moving down at 1 m/s; no tool)::

    >>> import numpy as np
    >>> from cfrpcut.sph import api
    >>> s = 1e-6
    >>> x = api.lattice(12, 12, s)                               # cell centres, bottom row first
    >>> scene = api.SphScene(x, s, phase=api.MATRIX,
    ...                      props=api.materials(), params=api.SphParams(spacing_m=s))
    >>> bottom, top = x[:, 1] < s, x[:, 1] > 11 * s
    >>> scene.roller(bottom, axis=1)                             # frictionless platens
    >>> scene.prescribe_velocity(top, (None, -1.0))
    >>> scene.fix(bottom & (x[:, 0] < s), axis=0)                # one particle pinned in x
    >>> sim = scene.build()
    >>> _ = sim.run(n_steps=50)
    >>> bool(sim.stress[:, 1].mean() < 0.0), sim.step
    (True, 50)

Phases: `MATRIX` (0), `FIBRE` (1), `EHM` (2), one per particle; the fibre angle is one per
scene (it is in the fibre and EHM props, `materials(fibre_angle_deg=θ)`). Boundary
conditions are per particle and component: `fix` (held at rest), `roller` (the normal
component fixed), `prescribe_velocity` (a constant velocity, or a function of time applied
piecewise constant per block: `velocity_program`). A rigid tool is optional (`Tool`); without
one the engine's tool is parked far away at rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cfrpcut.engine import layout as L
from cfrpcut.engine.driver import run as _engine_run
from cfrpcut.engine.state import EngineConfig, EngineState, make_state
from cfrpcut.materials import data as _data
from cfrpcut.materials import props as _P
from cfrpcut.sph import step as S
from cfrpcut.sph.method import SphParams, method_arrays, phase_moduli
from cfrpcut.sph.particles import EHM, FIBRE, MATRIX, Particles

__all__ = ["MATRIX", "FIBRE", "EHM", "SphParams", "Tool", "SphScene", "SphSim", "lattice",
           "materials", "materials_from_case", "densities_from_case", "numerics",
           "DEFAULT_DENSITIES"]

#: densities of the phases (kg/m³), data.py's numbers
DEFAULT_DENSITIES = {MATRIX: _data.MATRIX_DENSITY_KG_PER_M3, FIBRE: _data.FIBRE_DENSITY_KG_PER_M3,
                     EHM: _data.EHM_DENSITY_KG_PER_M3}


def lattice(nx: int, ny: int, spacing: float, origin=(0.0, 0.0)) -> np.ndarray:
    """Cell centres (nx·ny, 2) of a square lattice: (x0 + (i + ½)s, y0 + (j + ½)s), x fastest,
    bottom row first (the convention of `particles.scene_particles`)."""
    gx, gy = np.meshgrid(origin[0] + spacing * (np.arange(nx) + 0.5),
                         origin[1] + spacing * (np.arange(ny) + 0.5))
    return np.ascontiguousarray(np.column_stack([gx.ravel(), gy.ravel()]))


def materials(*, fibre_angle_deg: float = 0.0, mode: str = "sph", fibre: dict | None = None,
              matrix: dict | None = None, ehm: dict | None = None) -> dict:
    """Props of the three phases from plain numbers (the builders' keywords, data.py defaults):
    e.g. `materials(matrix={"E_GPa": 3.0, "nu": 0.35})`. Returns {"fibre", "matrix", "ehm"}."""
    return {"fibre": _P.fibre_props(**(fibre or {}), mode=mode, fibre_angle_deg=fibre_angle_deg),
            "matrix": _P.matrix_props(**(matrix or {}), mode=mode),
            "ehm": _P.ehm_props(**(ehm or {}), fibre_angle_deg=fibre_angle_deg)}


def materials_from_case(case, fibre_angle_deg: float | None = None) -> dict:
    """Props of a validated case's `materials` and `damage.sph` blocks (SPH mode); the fibre
    angle defaults to the case's `workpiece.fibre_orientation_deg`."""
    theta = case.workpiece.fibre_orientation_deg if fibre_angle_deg is None else fibre_angle_deg
    return _P.props_from_config(case.materials, case.damage.sph, mode="sph",
                                fibre_angle_deg=float(theta))


def numerics(spacing_m: float | None = None, *, case=None, h_factor: float | None = None,
             kernel: int | None = None, alpha: float | None = None, beta: float | None = None,
             tensile_control: bool | None = None, cfl: float | None = None,
             **other) -> SphParams:
    """`SphParams` from a case's `method` block (`case=`) or the dataclass defaults, with the
    given numbers replaced: h_factor (h = h_factor × spacing), kernel (`kernels.WENDLAND_C2` /
    `CUBIC_SPLINE`), Monaghan α, β, tensile_control (True: the pair-error hourglass control
    of the cutting runs, α_hg = method.HOURGLASS_ALPHA; False: off), cfl; `other`: any
    further `SphParams` field (skin_factor, av_mode, tc_mode, tc_coef, ...)."""
    from dataclasses import replace

    from cfrpcut.sph import equations as eq
    from cfrpcut.sph.method import HOURGLASS_ALPHA
    if case is not None:
        base = SphParams.from_case(case)
        if spacing_m is not None:
            base = replace(base, spacing_m=float(spacing_m))
    elif spacing_m is None:
        raise ValueError("give spacing_m or case")
    else:
        base = SphParams(spacing_m=float(spacing_m))
    kw = {k: v for k, v in dict(h_factor=h_factor, kernel=kernel, alpha=alpha, beta=beta,
                                cfl=cfl).items() if v is not None}
    if tensile_control is not None:
        kw.update(tc_mode=eq.TENSILE_HOURGLASS if tensile_control else eq.TENSILE_OFF,
                  tc_coef=HOURGLASS_ALPHA if tensile_control else 0.0)
    return replace(base, **kw, **other)


def densities_from_case(case) -> dict:
    """{phase: kg/m³} of a case's materials block."""
    m = case.materials
    return {MATRIX: m.matrix.density_kg_per_m3, FIBRE: m.fibre.density_kg_per_m3,
            EHM: m.ehm.density_kg_per_m3}


@dataclass
class Tool:
    """A rigid tool: `geom_m` from `scene.tool.tool_geometry(...)` in metres, its reference
    point (lowest point of the edge fillet) at `start_m`, moving at `speed_m_per_s` along
    `direction` after a cosine ramp over `ramp_travel_m`; penalty contact and Coulomb friction
    of the engine (docs/engine.md)."""

    geom_m: np.ndarray
    start_m: tuple
    speed_m_per_s: float
    direction: tuple = (1.0, 0.0)
    ramp_travel_m: float = 0.0
    friction_mu: float = 0.3
    penalty_c: float = 0.4

    @classmethod
    def from_profile(cls, *, edge_radius_m, rake_deg, clearance_deg, rake_length_m,
                     flank_length_m, **kw) -> "Tool":
        from cfrpcut.scene.tool import tool_geometry
        return cls(tool_geometry(edge_radius_m, rake_deg, clearance_deg, rake_length_m,
                                 flank_length_m), **kw)


def _no_tool(x: np.ndarray, spacing: float) -> Tool:
    """A tiny tool parked far from the particles, at rest (the engine always has one)."""
    from cfrpcut.scene.tool import tool_geometry
    far = float(np.max(np.abs(x))) + 1e3 * spacing
    return Tool(tool_geometry(0.1 * spacing, 0.0, 5.0, spacing, spacing), (far, far), 0.0)


@dataclass
class SphScene:
    """A custom 2D SPH scene (SI). x (n, 2) particle centres, spacing the lattice spacing
    (each particle carries ρ s² per unit width); phase (n,) or one int for all; props:
    `materials(...)` / `materials_from_case(case)`; params: `SphParams` (h factor, kernel,
    α, tensile control, cfl, …; `SphParams.from_case(case)` for a config's numerics);
    densities {phase: kg/m³}; v0 (n, 2) initial velocities."""

    x: np.ndarray
    spacing: float
    phase: np.ndarray | int = MATRIX
    props: dict = field(default_factory=materials)
    params: SphParams | None = None
    densities: dict = field(default_factory=lambda: dict(DEFAULT_DENSITIES))
    v0: np.ndarray | None = None
    tool: Tool | None = None
    fibre_d2: float = _data.SPH_DAMAGE["d2"]
    history_every: int = 10
    health_every: int = 200
    v_limit_m_per_s: float | None = None

    def __post_init__(self):
        self.x = np.ascontiguousarray(self.x, dtype=np.float64)
        n = self.x.shape[0]
        ph = np.broadcast_to(np.asarray(self.phase, dtype=np.int64), (n,)).copy()
        if np.any((ph < MATRIX) | (ph > EHM)):
            raise ValueError("phase must be 0 (matrix), 1 (fibre) or 2 (EHM)")
        self.phase = ph
        if self.params is None:
            self.params = SphParams(spacing_m=self.spacing)
        self.fixed = np.zeros((n, 2), bool)
        self.prescribed = np.zeros((n, 2), bool)
        self.prescribed_v = np.zeros((n, 2))
        self.programs: list = []          # (mask (n, 2), v(t) -> (2,))

    # boundary conditions ------------------------------------------------------------------
    def fix(self, mask, axis=None) -> None:
        """Hold the particles of `mask` at rest: both components (axis None) or one (0 x, 1 y)."""
        m = np.asarray(mask, bool)
        for a in ((0, 1) if axis is None else (axis,)):
            self.fixed[m, a] = True

    def roller(self, mask, axis: int) -> None:
        """A roller (frictionless support): the `axis` component (its normal) held at 0."""
        self.fix(mask, axis)

    def prescribe_velocity(self, mask, v) -> None:
        """Constant velocity of the particles of `mask`; v = (vx, vy), None leaves that
        component free (a moving frictionless platen: (None, −V))."""
        m = np.asarray(mask, bool)
        for a in (0, 1):
            if v[a] is not None:
                self.prescribed[m, a] = True
                self.prescribed_v[m, a] = float(v[a])

    def velocity_program(self, mask, v_of_t, axes=(0, 1)) -> None:
        """Time-dependent prescribed velocity v_of_t(t) -> (vx, vy) on the `axes` of `mask`,
        set at the middle of each block (piecewise constant per block: use short blocks,
        `SphSim.run(block_steps=…)`, for smooth programs such as a slow ramp)."""
        m = np.zeros((self.x.shape[0], 2), bool)
        for a in axes:
            m[np.asarray(mask, bool), a] = True
        self.prescribed |= m
        self.programs.append((m, v_of_t))

    # build --------------------------------------------------------------------------------
    def particles(self) -> Particles:
        rho = np.array([self.densities[int(k)] for k in self.phase], dtype=np.float64)
        s = float(self.spacing)
        return Particles(x=self.x.copy(), phase=self.phase.copy(), mass=rho * s * s, rho0=rho,
                         fixed=self.fixed.copy(), offset=np.full(self.x.shape[0], 0.5 * s),
                         ehm=(self.phase == EHM).astype(np.uint8), spacing=s)

    def build(self) -> "SphSim":
        """The engine state (particles, method arrays, BCs, tool) wrapped in an `SphSim`."""
        p = self.particles()
        tool = self.tool if self.tool is not None else _no_tool(self.x, self.spacing)
        rho_min = min(self.densities[int(k)] for k in np.unique(self.phase))
        c_max = float(np.sqrt(max(phase_moduli(self.props).values()) / rho_min))
        cfg = EngineConfig(
            mass_scale=1.0, cutting_speed_m_per_s=float(tool.speed_m_per_s), speed_scale=1.0,
            direction=tuple(tool.direction), safety=1.0,   # stable_dt already applies the cfl
            penalty_c=tool.penalty_c, friction_mu=tool.friction_mu,
            ramp_travel_m=float(tool.ramp_travel_m), pen_limit_m=0.5 * self.spacing,
            v_limit_m_per_s=c_max if self.v_limit_m_per_s is None else self.v_limit_m_per_s,
            history_every=self.history_every, health_every=self.health_every)
        free_prescribed = self.prescribed & ~self.fixed
        st = make_state(p.x, p.mass, tool.geom_m, np.asarray(tool.start_m, float), cfg,
                        v=self.v0, offset=p.offset, ehm=p.ehm, fixed=self.fixed,
                        prescribed=free_prescribed, prescribed_v=self.prescribed_v,
                        method=method_arrays(p, self.props, self.params, self.fibre_d2))
        return SphSim(st, p, self.params, [(m & ~self.fixed, f) for m, f in self.programs])


class SphSim:
    """A built SPH scene: `run(n_steps=… | t_end=…)` advances it with the engine (velocity
    Verlet, `step.run_block`); fields are live views of the state (SI)."""

    def __init__(self, state: EngineState, particles: Particles, params: SphParams, programs):
        self.state = state
        self.particles = particles
        self.params = params
        self.programs = programs

    def _apply_programs(self, t: float) -> None:
        bc_v, v = self.state.bc_v, self.state.v
        for m, f in self.programs:
            val = np.asarray(f(t), float)
            for a in (0, 1):
                bc_v[m[:, a], a] = val[a]
                if not self.state.isc[L.I_STARTED]:
                    v[m[:, a], a] = val[a]

    def run(self, n_steps: int | None = None, t_end: float | None = None,
            block_steps: int | None = None, on_block=None) -> "SphSim":
        """Advance by n_steps and/or to t_end (engine.driver.run: a failed health check
        raises `engine.driver.HealthError` with the state reset to the last good block).
        With velocity programs the run goes in blocks of `block_steps` (default 10) and sets
        each program at the block's middle time. Returns self."""
        if not self.programs:
            _engine_run(self.state, S.run_block, n_steps=n_steps, t_end=t_end,
                        block_steps=block_steps, on_block=on_block)
            return self
        nb = int(block_steps or 10)
        step_end = None if n_steps is None else self.state.step + int(n_steps)
        t_stop = np.inf if t_end is None else float(t_end)
        while (step_end is None or self.state.step < step_end) and self.state.time < t_stop:
            k = nb if step_end is None else min(nb, step_end - self.state.step)
            dt = self.state.dt if self.state.dt > 0 else 0.0
            self._apply_programs(self.state.time + 0.5 * k * dt)
            _engine_run(self.state, S.run_block, n_steps=k, t_end=t_end, block_steps=k,
                        on_block=on_block)
        return self

    # fields (live arrays of the state) -------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        return self.state.x

    @property
    def v(self) -> np.ndarray:
        return self.state.v

    @property
    def stress(self) -> np.ndarray:
        """Cauchy stress (n, 6), Voigt (xx, yy, zz, xy, yz, xz), Pa."""
        return self.state.method["stress"]

    @property
    def F(self) -> np.ndarray:
        return self.state.method["F"]

    @property
    def rho(self) -> np.ndarray:
        return self.state.method["rho"]

    @property
    def phase(self) -> np.ndarray:
        return self.state.method["phase"]

    @property
    def reactions(self) -> np.ndarray:
        """Reaction forces at prescribed DOFs (n, 2), N/m."""
        return self.state.rbc

    @property
    def time(self) -> float:
        return self.state.time

    @property
    def step(self) -> int:
        return self.state.step

    @property
    def dt(self) -> float:
        return self.state.dt

    def history(self) -> dict:
        """Engine history columns (layout.HISTORY_COLUMNS: step, time, tool forces, every
        energy term, residual), sampled every `history_every` steps."""
        return self.state.history_dict()
