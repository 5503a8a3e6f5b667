"""Index constants of the engine's flat arrays (shared by the kernels, the driver and the methods).

The engine state travels into Numba as one tuple `E` of arrays (see `state.py`, order
`ENGINE_FIELDS`); scalars live in three small arrays so that kernels can update them in
place: `par` (float64 parameters, set once per run), `sc` (float64 state scalars), `isc`
(int64 counters). A contributor writes into `out` (its stable step and its energy terms).
"""

# ---- par: float64 parameters (constant during a run) --------------------------------------
P_DT_FIXED = 0        # s; > 0: use this step and ignore the contributors' estimates
P_SAFETY = 1          # time-step safety factor applied to min(contributor dt)
P_MASS_SCALE = 2      # uniform mass-scaling factor f (m_inertial = f * m_physical)
P_PEN_C = 3           # penalty factor c: k_i = c * m_i / dt**2 (stable for c < 4; see docs/engine.md)
P_ZETA = 4            # contact damping ratio: f_d = -2 zeta sqrt(k m) v_n
P_MU = 5              # Coulomb friction coefficient
P_KT_RATIO = 6        # tangential (stick) penalty stiffness / normal penalty stiffness
P_RAMP_TIME = 7       # s; cosine ramp of the tool velocity over [0, ramp_time]
P_PEN_LIMIT = 8       # m; health: penetration beyond this stops the run
P_V_LIMIT = 9         # m/s; health: a node faster than this stops the run
P_DT_GROWTH = 10      # largest relative growth of dt from one step to the next
P_SPEED = 11          # m/s, scaled cutting speed (informational; the program drives the tool)
P_EFF_SPEED = 12      # m/s, sqrt(f) * scaled speed (the measure of quasi-static-ness)
P_ADDED_MASS = 13     # kg (per unit width in 2D): (f - 1) * sum of physical masses
P_PAR_MIN = 14        # per-node passes run in parallel chunks from this many nodes on
P_CHUNK = 15          # nodes per chunk of a parallel per-node pass
NPAR = 16

# ---- sc: float64 state scalars ----------------------------------------------------------------
S_TIME = 0
S_DT = 1              # the step the next step will take
S_E0 = 2              # initial value of the energy sum (balance reference)
S_TOOL_X = 3          # tool reference point (lowest point of the edge fillet), m
S_TOOL_Y = 4
S_TOOL_DX = 5         # tool displacement during the last step, m
S_TOOL_DY = 6
S_TOOL_X0 = 7         # tool reference point at t = 0
S_TOOL_Y0 = 8
S_T_END = 9           # stop when time >= this (driver-set; not part of the arithmetic)
NSC = 16

# ---- isc: int64 counters -----------------------------------------------------------------------
I_STEP = 0
I_STARTED = 1         # 0 until the initial force evaluation has been done
I_STEP_END = 2        # stop when step >= this (driver-set)
I_HIST_EVERY = 3      # record a history row when step % every == 0
I_HIST_N = 4          # rows written into the current block's buffer
I_FAIL = 5            # health code found inside a block (0 = healthy)
I_FAIL_NODE = 6
I_FAIL_STEP = 7
I_HEALTH_EVERY = 8    # in-block health check every this many steps (0: only after blocks)
I_NPROJECTED = 9      # nodes projected out of the tool at the start
NISC = 16

# ---- out: what a contributor reports (cumulative energies, J per unit width in 2D) -----------
O_DT = 0              # stable step of the contributor for the *physical* masses (min-reduced; engine applies sqrt(f) and safety)
O_INTERNAL = 1        # stress power integrated (stored elastic + plastic + damage dissipation)
O_PLASTIC = 2         # informational: the plastic part of O_INTERNAL (not summed again)
O_VISCOUS = 3         # artificial / bulk viscosity and other viscous dissipation
O_HOURGLASS = 4       # hourglass control work
O_ARTSTRESS = 5       # artificial-stress work (SPH)
O_COHESIVE = 6        # cohesive traction work (stored + dissipated)
O_DAMAGE = 7          # informational: damage release, part of O_INTERNAL / O_COHESIVE
O_ERODED = 8          # energy removed with eroded elements / deactivated nodes
O_SELF_CONTACT = 9    # work of the workpiece's self-contact forces (FEM; stored + dissipated)
NOUT = 12
# the disjoint terms that enter the balance (O_PLASTIC and O_DAMAGE are parts of these)
BALANCE_OUT = (O_INTERNAL, O_VISCOUS, O_HOURGLASS, O_ARTSTRESS, O_COHESIVE, O_ERODED, O_SELF_CONTACT)

# ---- health codes ------------------------------------------------------------------------------
H_OK = 0
H_NONFINITE = 1
H_PENETRATION = 2
H_VELOCITY = 3
H_EHM = 4
H_TIMESTEP = 5
HEALTH_NAMES = {
    H_NONFINITE: "non-finite position/velocity/force",
    H_PENETRATION: "penetration beyond the limit",
    H_VELOCITY: "runaway velocity",
    H_EHM: "tool touches EHM material",
    H_TIMESTEP: "non-finite or non-positive time step / time",
}

# ---- history columns -----------------------------------------------------------------------
HISTORY_COLUMNS = (
    "step", "time_s", "dt_s", "tool_x_m", "tool_y_m",
    "Fx_N", "Fy_N",            # force of the workpiece on the tool (per unit width in 2D)
    "Fc_N", "Ft_N",            # Fc = -F.x, Ft = F.y (DESIGN.md)
    "Rx_N", "Ry_N",            # sum of the reactions at prescribed/fixed degrees of freedom
    "kinetic_J", "internal_J", "plastic_J", "viscous_J", "hourglass_J", "artificial_stress_J",
    "cohesive_J", "damage_J", "eroded_J",
    "penalty_J",               # stored normal + tangential penalty spring energy
    "friction_J",              # friction slip work (dissipated)
    "contact_damping_J",       # contact damping work (dissipated)
    "external_tool_J",         # work of the tool on the workpiece
    "external_bc_J",           # work of the reactions at prescribed velocities
    "residual_J",              # balance residual (sum of the terms - external work - initial)
    "max_penetration_m", "n_contact",
    "self_contact_J",          # the contributor's self-contact work (FEM; 0 for SPH)
)
NHIST = len(HISTORY_COLUMNS)
HCOL = {name: k for k, name in enumerate(HISTORY_COLUMNS)}

# ---- the engine tuple E: field order (kernels index it with these constants) ---------------
ENGINE_FIELDS = (
    "x", "v", "f", "m", "offset", "ehm", "active", "bc", "bc_v", "ft", "fcon", "pen",
    "w_tool", "w_bc", "w_fric", "w_damp", "rbc", "node_id",
    "geom", "prog_t", "prog_v", "par", "sc", "isc", "out",
)
(E_X, E_V, E_F, E_M, E_OFFSET, E_EHM, E_ACTIVE, E_BC, E_BC_V, E_FT, E_FCON, E_PEN,
 E_W_TOOL, E_W_BC, E_W_FRIC, E_W_DAMP, E_RBC, E_NODE_ID,
 E_GEOM, E_PROG_T, E_PROG_V, E_PAR, E_SC, E_ISC, E_OUT) = range(len(ENGINE_FIELDS))
# per-node arrays: a method that re-sorts its nodes must permute all of these (kernels.permute_nodes)
PER_NODE_FIELDS = ENGINE_FIELDS[:18]
