"""Rigid-tool contact: Coulomb friction (stick, slip, reversal), penetration at cutting-scene
loads, and the signs of Fc/Ft against the reactions at the fixed nodes (DESIGN.md)."""

import math

import numpy as np
import pytest

from cfrpcut.engine import EngineConfig, make_state, run
from cfrpcut.engine.springs import grid, run_block, springs_data
from cfrpcut.materials.data import (FIBRE, FIBRE_DENSITY_KG_PER_M3,
                                    MATRIX_DENSITY_KG_PER_M3)
from cfrpcut.scene.tool import tool_geometry

# a tool with a flat bottom (clearance 0): the flank face is the line y = tool_y, x in [-5, 0]
FLAT = tool_geometry(0.5, 25.0, 0.0, 5.0, 5.0)
MU, N_LOAD, M, DT, C = 0.3, 1.0, 1.0, 0.01, 0.4
K = C * M / DT**2          # the engine's penalty stiffness k = c m / dt^2
OFFSET = 0.5


def pressed_node(t_load=0.0, alpha=0.0, fixed_x=False, program=None):
    """One node pressed up (+y) by N against the tool's flat bottom. It starts touching the
    face (gap 0: a node starting inside would be projected out, docs/engine.md), so the
    suddenly applied load N rings the normal penalty (damped by zeta and alpha)."""
    x = np.array([[-3.0, -OFFSET]])
    data = springs_data(1, load=[[t_load, N_LOAD]], mass=[M], alpha=alpha, dt_report=1.0)
    kw = dict(cutting_speed_m_per_s=0.0, ramp_travel_m=0.0, dt_fixed_s=DT, penalty_c=C,
              friction_mu=MU, contact_zeta=0.05, pen_limit_m=0.1, history_every=1)
    if program is not None:
        kw.update(program_t_s=program[0], program_v_m_per_s=program[1])
    cfg = EngineConfig(**kw)
    fixed = np.array([[fixed_x, False]])
    return make_state(x, [M], FLAT, (0.0, 0.0), cfg, offset=[OFFSET], fixed=fixed, method=data)


def test_stick_below_mu_n():
    t_load = 0.5 * MU * N_LOAD
    st = pressed_node(t_load=t_load, alpha=20.0)
    x0 = st.x[0, 0]
    run(st, run_block, n_steps=3000)
    h = st.history_dict()
    # stick: no slip work at all, the node only moves by the elastic tangential penalty T/kt
    assert h["friction_J"].max() == 0.0
    assert st.x[0, 0] - x0 == pytest.approx(t_load / K, rel=1e-6)  # damped out by e^-300
    # the friction force carries the load: the workpiece pushes the tool by +T along x
    assert h["Fx_N"][-1] == pytest.approx(t_load, rel=1e-6)
    assert h["Fy_N"][-1] == pytest.approx(N_LOAD, rel=1e-9)  # the node pushes the tool up


def test_slip_at_mu_n():
    t_load = 1.5 * MU * N_LOAD
    st = pressed_node(t_load=t_load)
    x0 = st.x[0, 0]
    run(st, run_block, n_steps=400)
    h = st.history_dict()
    # slip: friction is mu N; the normal force rings after the sudden load and decays as
    # e^(-zeta w t) = e^(-12.6) = 3e-6 by the end (w = sqrt(k/m) = 63, zeta = 0.05)
    assert h["Fx_N"][-1] == pytest.approx(MU * N_LOAD, rel=1e-5)
    # and the node slides with a = (T - mu N) / m; the ringing moves the friction around its
    # mean by a decaying oscillation whose effect on x is ~ mu N / (m w^2) = 8e-5 against 1.2
    a = (t_load - MU * N_LOAD) / M
    assert st.x[0, 0] - x0 == pytest.approx(0.5 * a * st.time**2, rel=1e-3)
    assert h["friction_J"][-1] > 0.0


def test_tool_moving_block_at_rest_and_reversal_without_lag():
    """The node is held in x (block at rest), the tool slides under it, then reverses. Closed
    form of the friction force vs tool travel s: min(kt s, mu N) forward; after the reversal
    at s_max, max(mu N - kt (s_max - s), -mu N): the elastic unloading starts at once. An
    implementation that stores the uncapped trial force would stay at +mu N until the tool
    came back by s_max - mu N / kt (here 5.5 times the elastic travel)."""
    v_tool = 1e-4
    t0, t_rev = 2.0, 7.0   # the normal load settles first (alpha: e^(-alpha t0 / 2) = e^-30)
    prog = ([0.0, t0, t0 + DT, t_rev, t_rev + DT],
            [[0.0, 0.0], [0.0, 0.0], [v_tool, 0.0], [v_tool, 0.0], [-v_tool, 0.0]])
    st = pressed_node(fixed_x=True, program=prog, alpha=30.0)
    run(st, run_block, t_end=12.0)
    h = st.history_dict()
    s = h["tool_x_m"] - 0.0
    i_rev = int(np.argmax(s))
    s_max = s[i_rev]
    f_node = -h["Fx_N"]  # friction force on the node (x), = minus the force on the tool
    fmax = MU * N_LOAD
    expect = np.where(np.arange(len(s)) <= i_rev, np.minimum(K * s, fmax),
                      np.maximum(fmax - K * (s_max - s), -fmax))
    # the normal force is N to e^-30 once settled and the algorithm is exact for a flat face:
    # rounding only (1e-9 of mu N)
    np.testing.assert_allclose(f_node, expect, rtol=0, atol=1e-9 * fmax)
    # it really went through stick, slip, reversal and slip the other way
    assert s_max > 5 * fmax / K and f_node[-1] == pytest.approx(-fmax, rel=1e-9)
    # block at rest: the x-reaction at the held DOF balances the friction force
    np.testing.assert_allclose(h["Rx_N"], -f_node, rtol=0, atol=1e-12)


@pytest.mark.parametrize("spacing", [1e-6, 0.25e-6])
@pytest.mark.parametrize("phase", ["fibre", "matrix"])
def test_penetration_below_5_percent_of_spacing_at_cutting_loads(spacing, phase):
    """Nodes of the cutting scene pressed against the tool by the fibre's compressive strength
    Xc (the largest stress the material can carry, Table 1) over their tributary length s,
    with the scene's time step (fibre wave speed, FE estimate L = A / l_max = s / sqrt 2 for a
    square Q4, safety 0.9) and mass scaling 100. Suddenly applied: the dynamic overshoot is
    included. The penalty k = c m / dt^2 gives p / s = Xc (dt/s)^2 / (c rho), independent of
    s and f (1.3 % static for a fibre node); the limit 0.05 s is the issue's."""
    rho = FIBRE_DENSITY_KG_PER_M3 if phase == "fibre" else MATRIX_DENSITY_KG_PER_M3
    c_fibre = math.sqrt(FIBRE["E1_GPa"] * 1e9 / FIBRE_DENSITY_KG_PER_M3)
    dt_crit = spacing / math.sqrt(2.0) / c_fibre
    load = FIBRE["Xc_GPa"] * 1e9 * spacing  # N per m of width on one node
    n = 5
    x = np.column_stack([-spacing * (1.0 + np.arange(n)), np.full(n, -0.5 * spacing)])
    mass = np.full(n, rho * spacing**2)
    data = springs_data(n, load=[[0.0, load]], mass=mass, dt_report=dt_crit, alpha=0.0)
    geom = tool_geometry(5e-6, 25.0, 0.0, 20e-6, 20e-6)
    cfg = EngineConfig(mass_scale=100.0, cutting_speed_m_per_s=0.0, ramp_travel_m=0.0,
                       pen_limit_m=spacing, history_every=1)
    st = make_state(x, mass, geom, (0.0, 0.0), cfg, offset=np.full(n, 0.5 * spacing), method=data)
    run(st, run_block, n_steps=300)
    h = st.history_dict()
    assert h["n_contact"][-1] == n
    assert h["max_penetration_m"].max() < 0.05 * spacing
    # and it is the penalty that carries the load (static value reached under damping)
    np.testing.assert_allclose(h["Fy_N"][-1], n * load, rtol=0.05)


def block_with_tool(direction, tool_start, fixed_side):
    """8 x 6 spring lattice, one side fixed; the tool pushed in along `direction`, stopped,
    and the block left to settle under mass-proportional damping."""
    x, pairs = grid(8, 6, 1.0)
    n = x.shape[0]
    fixed = np.zeros((n, 2), bool)
    if fixed_side == "right":
        fixed[x[:, 0] == x[:, 0].max()] = True
    else:
        fixed[x[:, 1] == 0.0] = True
    v = 0.01
    t_push = 60.0  # indents about 0.5 after the 0.1 gap
    d = np.asarray(direction, float)
    prog = ([0.0, t_push, t_push + 1.0], [v * d, v * d, [0.0, 0.0]])
    cfg = EngineConfig(cutting_speed_m_per_s=v, ramp_travel_m=0.05, friction_mu=0.3,
                       program_t_s=prog[0], program_v_m_per_s=prog[1], pen_limit_m=0.5,
                       history_every=10)
    data = springs_data(n, pairs, 1.0, x=x, mass=np.ones(n), alpha=0.3)
    geom = tool_geometry(0.5, 25.0, 10.0, 10.0, 10.0)
    st = make_state(x, np.ones(n), geom, tool_start, cfg, fixed=fixed, method=data)
    run(st, run_block, t_end=400.0)
    return st.history_dict()


def test_tool_plus_x_gives_positive_fc_equal_to_fixed_reaction():
    # the rake face's fillet front is at tool_x + r: 0.1 clear of the block's left face
    h = block_with_tool((1.0, 0.0), (-0.6, 1.5), "right")
    fc, rx = h["Fc_N"][-1], h["Rx_N"][-1]
    assert fc > 0.0
    # at rest the reactions balance the contact force: R = F, so Fc = -F.x = -Rx; 1 % (issue)
    # and the block has settled (damping e^-50 of the push)
    assert abs(fc + rx) < 0.01 * abs(fc)
    assert h["kinetic_J"][-1] < 1e-6 * h["internal_J"][-1]


def test_tool_minus_y_gives_positive_ft_equal_to_fixed_reaction():
    h = block_with_tool((0.0, -1.0), (3.5, 5.1), "bottom")
    ft, ry = h["Ft_N"][-1], h["Ry_N"][-1]
    assert ft > 0.0
    assert abs(ft - ry) < 0.01 * abs(ft)  # Ft = F.y = Ry at rest
    assert h["kinetic_J"][-1] < 1e-6 * h["internal_J"][-1]


def test_tool_touching_ehm_stops_the_run_and_inactive_nodes_leave_contact():
    from cfrpcut.engine import HealthError
    from cfrpcut.engine.layout import H_EHM, H_PENETRATION
    st = pressed_node()
    st.ehm[0] = 1
    with pytest.raises(HealthError) as err:
        run(st, run_block, n_steps=50)
    assert err.value.code == H_EHM and "EHM" in err.value.diagnosis and "node 0" in err.value.diagnosis
    st = pressed_node()
    st.par[8] = 1e-6  # penetration limit below the static N / k = 2.5e-4
    with pytest.raises(HealthError) as err:
        run(st, run_block, n_steps=200)
    assert err.value.code == H_PENETRATION
    st = pressed_node()
    st.active[0] = 0  # e.g. an FE node left without elements: no contact, it passes through
    run(st, run_block, n_steps=200)
    h = st.history_dict()
    assert h["n_contact"].max() == 0 and h["Fy_N"].max() == 0.0
    assert st.x[0, 1] > 0.0  # pushed by its load through the tool's face


def test_transient_ehm_touch_between_health_checks_is_caught():
    # the tool dips onto an EHM node and leaves again inside one block, no in-block checks
    v = 0.05
    prog = ([0.0, 1.0, 1.0 + DT, 2.0], [[0.0, -v], [0.0, -v], [0.0, v], [0.0, v]])
    x = np.array([[-3.0, -OFFSET - 0.02]])  # 0.02 below the flat face: touched for ~0.4 s
    data = springs_data(1, k_anchor=[[1.0, 1.0]], mass=[M], dt_report=1.0)
    cfg = EngineConfig(cutting_speed_m_per_s=0.0, ramp_travel_m=0.0, dt_fixed_s=DT,
                       program_t_s=prog[0], program_v_m_per_s=prog[1], pen_limit_m=0.1,
                       health_every=0, history_every=1)
    st = make_state(x, [M], FLAT, (0.0, 0.0), cfg, offset=[OFFSET], ehm=[1], method=data)
    from cfrpcut.engine import HealthError
    with pytest.raises(HealthError) as err:
        run(st, run_block, n_steps=300, block_steps=300)
    h = err.value.bad_state.history_dict()
    assert h["n_contact"].max() == 1 and h["n_contact"][-1] == 0  # it had left again
    assert "EHM" in err.value.diagnosis


def test_scene_scale_defaults_cutting_an_elastic_lattice():
    """SI scale with the engine's defaults: 1 µm lattice (springs ~ a 10 GPa solid), f = 100,
    speed x 60, the paper's tool 0.5 µm deep, 2 µm ramp, 4 µm of travel. The balance closes
    (< 1 % of the tool work), the contact stays shallow, and the workpiece resists the tool."""
    s = 1e-6
    x, pairs = grid(60, 25, s)
    n = x.shape[0]
    m = np.full(n, 1500.0 * s * s)
    fixed = np.zeros((n, 2), bool)
    fixed[x[:, 1] == 0.0] = True
    fixed[x[:, 0] == x[:, 0].max()] = True
    top = x[:, 1].max()
    geom = tool_geometry(5e-6, 25.0, 10.0, 40e-6, 40e-6)
    cfg = EngineConfig(mass_scale=100.0, speed_scale=60.0, history_every=50)
    data = springs_data(n, pairs, 10e9, x=x, mass=m)
    st = make_state(x, m, geom, (-4.5e-6, top + 0.5 * s - 0.5e-6), cfg, fixed=fixed,
                    offset=np.full(n, 0.5 * s), method=data)
    run(st, run_block, t_end=6e-6 / cfg.scaled_speed)  # the ramp takes 2 travel / V
    h = st.history_dict()
    w = h["external_tool_J"][-1]
    assert h["Fc_N"][-1] > 0.0 and h["Ft_N"][-1] > 0.0 and w > 0.0
    assert np.abs(h["residual_J"]).max() < 0.01 * w
    assert h["max_penetration_m"].max() < 0.1 * s
    assert st.n_projected == 0
