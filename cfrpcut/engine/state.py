"""The engine state: one object holding every array the next step reads, plus the method's.

Nodes are structure-of-arrays: positions `x` (n, dim), velocities `v` (n, dim), forces `f`
(n, dim), inertial (mass-scaled) masses `m` (n,), the contact offset (n,), the EHM flag (n,),
the active flag (n,), prescribed-DOF mask `bc` (n, dim) with the prescribed velocities
`bc_v` (n, dim) (fixed = prescribed zero), the stored friction force `ft`, the contact force
`fcon`, the penetration `pen`, per-node work accumulators and the reactions `rbc`. dim = 2
now; the kernels' per-node loops run over `dim` where the physics allows it (the tool's signed
distance is 2D). The method's own arrays (stress, neighbour lists, physical masses ...) live in
`state.method`, an ordered dict handed to the method's block loop as a tuple.

`EngineState.save(path)` / `EngineState.load(path)` write and read everything (npz), and a
resumed run is bit-identical (tests/test_engine.py).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from cfrpcut.engine import layout as L


@dataclass
class EngineConfig:
    """Engine numbers, SI. The case config (config/) maps onto this.

    mass_scale: uniform factor f (inertial mass = f × physical); stable dt grows by √f.
    cutting_speed_m_per_s × speed_scale = scaled tool speed V; √f·V is recorded.
    ramp_travel_m: the tool accelerates from rest over this travel with a cosine velocity
    ramp (v = V·½(1 − cos(π t/T_r)), T_r = 2·travel/V); 0 disables it.
    penalty_c: k_i = c·m_i/dt² (ω dt = √c alone; with an element at its own limit (2·safety)²
    + c must stay < 4: c = 0.4 with safety 0.9 gives 3.64).
    """

    mass_scale: float = 1.0
    cutting_speed_m_per_s: float = 500e-3 / 60.0
    speed_scale: float = 1.0
    direction: tuple = (1.0, 0.0)
    safety: float = 0.9
    dt_fixed_s: float = 0.0
    dt_growth: float = 0.01
    penalty_c: float = 0.4
    contact_zeta: float = 0.05
    friction_mu: float = 0.3
    tangential_ratio: float = 1.0
    ramp_travel_m: float = 2e-6
    pen_limit_m: float = 0.25e-6
    v_limit_m_per_s: float = 1e3
    history_every: int = 100
    health_every: int = 200
    parallel_min_nodes: int = 8192
    parallel_chunk_nodes: int = 1024
    # optional tool program: knot times (k,) and velocities (k, 2); default: V·direction
    program_t_s: tuple | None = None
    program_v_m_per_s: tuple | None = None

    @property
    def scaled_speed(self) -> float:
        return self.cutting_speed_m_per_s * self.speed_scale

    @property
    def effective_speed(self) -> float:
        """√f·V: the measure of how far from quasi-static a run is (DESIGN.md)."""
        return math.sqrt(self.mass_scale) * self.scaled_speed


class EngineState:
    """All engine arrays (layout.ENGINE_FIELDS) + the method's arrays + the history so far."""

    def __init__(self, arrays: dict, method: dict | None = None, history: list | None = None):
        for name in L.ENGINE_FIELDS:
            setattr(self, name, arrays[name])
        self.method = dict(method or {})
        self.history = list(history or [])

    # -- the tuples handed to Numba --------------------------------------------------------
    def engine_tuple(self):
        return tuple(getattr(self, name) for name in L.ENGINE_FIELDS)

    def data(self):
        return tuple(self.method.values())

    # -- convenience -----------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return self.x.shape[0]

    @property
    def step(self) -> int:
        return int(self.isc[L.I_STEP])

    @property
    def time(self) -> float:
        return float(self.sc[L.S_TIME])

    @property
    def dt(self) -> float:
        return float(self.sc[L.S_DT])

    @property
    def added_mass(self) -> float:
        return float(self.par[L.P_ADDED_MASS])

    @property
    def effective_speed(self) -> float:
        return float(self.par[L.P_EFF_SPEED])

    @property
    def n_projected(self) -> int:
        """Nodes projected out of the tool at the start (a guard; 0 in a proper scene)."""
        return int(self.isc[L.I_NPROJECTED])

    def history_array(self) -> np.ndarray:
        if not self.history:
            return np.empty((0, L.NHIST))
        return np.vstack(self.history)

    def history_dict(self) -> dict:
        h = self.history_array()
        return {name: h[:, k] for k, name in enumerate(L.HISTORY_COLUMNS)}

    def copy(self) -> "EngineState":
        return EngineState({n: getattr(self, n).copy() for n in L.ENGINE_FIELDS},
                           {k: np.copy(a) for k, a in self.method.items()},
                           [h.copy() for h in self.history])

    def assign(self, other: "EngineState") -> None:
        """Copy other's values into this state's arrays in place."""
        for n in L.ENGINE_FIELDS:
            getattr(self, n)[...] = getattr(other, n)
        for k, a in other.method.items():
            self.method[k][...] = a
        self.history = [h.copy() for h in other.history]

    # -- checkpoint --------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write every array (engine, method, history) to an npz file (atomically)."""
        payload = {f"engine__{n}": getattr(self, n) for n in L.ENGINE_FIELDS}
        payload.update({f"method__{k}": a for k, a in self.method.items()})
        payload["history"] = self.history_array()
        payload["method_order"] = np.array(list(self.method.keys()), dtype=object).astype(str)
        tmp = str(path) + ".tmp.npz"
        np.savez(tmp, **payload)
        import os
        os.replace(tmp, path)

    @classmethod
    def load(cls, path) -> "EngineState":
        with np.load(path, allow_pickle=False) as z:
            arrays = {n: z[f"engine__{n}"].copy() for n in L.ENGINE_FIELDS}
            order = [str(k) for k in z["method_order"]]
            method = {k: z[f"method__{k}"].copy() for k in order}
            hist = z["history"]
            history = [hist.copy()] if hist.shape[0] else []
        return cls(arrays, method, history)


def make_state(x, mass, geom, tool_start, config: EngineConfig, *, v=None, offset=None,
               ehm=None, active=None, fixed=None, prescribed=None, prescribed_v=None,
               method=None) -> EngineState:
    """Build a state from node data (SI, per unit width in 2D).

    x (n, 2) positions; mass (n,) *physical* masses (the engine multiplies by f);
    geom: `scene.tool.tool_geometry(...)` in metres; tool_start: the tool reference point at
    t = 0; v initial velocities; offset contact offsets (SPH: half the spacing, FE: 0);
    ehm: nodes of EHM material (tool contact with them is a health failure); active: nodes
    taking part in contact; fixed (n, 2) bool: DOFs held at rest; prescribed (n, 2) bool with
    prescribed_v (n, 2): DOFs moved at a constant velocity; method: ordered dict of the
    method's arrays (its block loop receives them as a tuple, in this order).
    """
    x = np.ascontiguousarray(x, dtype=np.float64).copy()
    n, dim = x.shape
    if dim != 2:
        raise ValueError(f"positions have dim = {dim}: the engine's tool contact is 2D for now")
    mass = np.asarray(mass, dtype=np.float64)
    if mass.shape != (n,) or np.any(mass <= 0.0):
        raise ValueError("mass must be (n,) and positive")
    f_scale = float(config.mass_scale)
    if f_scale < 1.0:
        raise ValueError(f"mass_scale = {f_scale}: must be >= 1")
    bc = np.zeros((n, dim), dtype=np.uint8)
    bc_v = np.zeros((n, dim))
    if fixed is not None:
        bc[np.asarray(fixed, dtype=bool)] = 1
    if prescribed is not None:
        pm = np.asarray(prescribed, dtype=bool)
        bc[pm] = 1
        bc_v[pm] = np.asarray(prescribed_v, dtype=np.float64)[pm]
    vel = np.zeros((n, dim)) if v is None else np.ascontiguousarray(v, dtype=np.float64).copy()
    vel[bc == 1] = bc_v[bc == 1]

    V = config.scaled_speed
    d = np.asarray(config.direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    if config.program_t_s is None:
        prog_t = np.array([0.0])
        prog_v = (V * d).reshape(1, 2)
    else:
        prog_t = np.asarray(config.program_t_s, dtype=np.float64)
        prog_v = np.asarray(config.program_v_m_per_s, dtype=np.float64).reshape(-1, 2)
        if np.any(np.diff(prog_t) <= 0.0):
            raise ValueError("tool program times must increase strictly")
    v0 = float(np.linalg.norm(prog_v[0]))
    ramp_time = 2.0 * config.ramp_travel_m / v0 if (config.ramp_travel_m > 0 and v0 > 0) else 0.0

    par = np.zeros(L.NPAR)
    par[L.P_DT_FIXED] = config.dt_fixed_s
    par[L.P_SAFETY] = config.safety
    par[L.P_MASS_SCALE] = f_scale
    par[L.P_PEN_C] = config.penalty_c
    par[L.P_ZETA] = config.contact_zeta
    par[L.P_MU] = config.friction_mu
    par[L.P_KT_RATIO] = config.tangential_ratio
    par[L.P_RAMP_TIME] = ramp_time
    par[L.P_PEN_LIMIT] = config.pen_limit_m
    par[L.P_V_LIMIT] = config.v_limit_m_per_s
    par[L.P_DT_GROWTH] = config.dt_growth
    par[L.P_SPEED] = V
    par[L.P_EFF_SPEED] = config.effective_speed
    par[L.P_ADDED_MASS] = (f_scale - 1.0) * float(mass.sum())
    par[L.P_PAR_MIN] = config.parallel_min_nodes
    par[L.P_CHUNK] = max(1, int(config.parallel_chunk_nodes))
    if not (0.0 < config.penalty_c < 4.0):
        raise ValueError(f"penalty_c = {config.penalty_c}: must be in (0, 4) for stability")
    if config.friction_mu > 0 and config.tangential_ratio <= 0:
        raise ValueError("tangential_ratio must be > 0 when friction_mu > 0")

    sc = np.zeros(L.NSC)
    sc[L.S_TOOL_X], sc[L.S_TOOL_Y] = float(tool_start[0]), float(tool_start[1])
    sc[L.S_TOOL_X0], sc[L.S_TOOL_Y0] = sc[L.S_TOOL_X], sc[L.S_TOOL_Y]
    sc[L.S_T_END] = np.inf
    isc = np.zeros(L.NISC, dtype=np.int64)
    isc[L.I_HIST_EVERY] = max(1, int(config.history_every))
    isc[L.I_HEALTH_EVERY] = max(0, int(config.health_every))
    isc[L.I_STEP_END] = np.iinfo(np.int64).max

    arrays = dict(
        x=x, v=vel, f=np.zeros((n, dim)), m=f_scale * mass,
        offset=np.zeros(n) if offset is None else np.ascontiguousarray(offset, dtype=np.float64).copy(),
        ehm=np.zeros(n, np.uint8) if ehm is None else np.asarray(ehm).astype(np.uint8),
        active=np.ones(n, np.uint8) if active is None else np.asarray(active).astype(np.uint8),
        bc=bc, bc_v=bc_v, ft=np.zeros((n, dim)), fcon=np.zeros((n, dim)), pen=np.zeros(n),
        w_tool=np.zeros(n), w_bc=np.zeros(n), w_fric=np.zeros(n), w_damp=np.zeros(n),
        rbc=np.zeros((n, dim)), node_id=np.arange(n, dtype=np.int64),
        geom=np.ascontiguousarray(geom, dtype=np.float64).copy(), prog_t=prog_t,
        prog_v=np.ascontiguousarray(prog_v), par=par, sc=sc, isc=isc, out=np.zeros(L.NOUT),
    )
    return EngineState(arrays, copy.copy(method) if method else {})
