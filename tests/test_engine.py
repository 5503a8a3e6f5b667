"""Engine verification with trivial contributors: integrator, energies, health check,
determinism (threads, block sizes, restart). Contact and friction: test_engine_contact.py."""

import math

import numba
import numpy as np
import pytest

from cfrpcut.engine import EngineConfig, HealthError, make_state, run
from cfrpcut.engine.layout import H_NONFINITE, HCOL
from cfrpcut.engine.springs import grid, run_block, springs_data
from cfrpcut.engine.state import EngineState
from cfrpcut.scene.tool import tool_geometry

FAR = (-1e3, 1e3)  # tool parked far from the nodes
GEOM = tool_geometry(0.5, 25.0, 10.0, 10.0, 10.0)


def chain(n_inner=20, k=1.0, m=1.0, amplitude=0.01, **cfg_kw):
    """A longitudinal mass-spring chain, both ends fixed, started in its first mode."""
    n = n_inner + 2
    j = np.arange(n)
    x = np.column_stack([j * 1.0, np.zeros(n)])
    x[:, 0] += amplitude * np.sin(np.pi * j / (n_inner + 1))  # exact discrete eigenvector
    pairs = np.column_stack([j[:-1], j[1:]])
    mass = np.full(n, m)
    fixed = np.zeros((n, 2), bool)
    fixed[0] = fixed[-1] = True
    fixed[:, 1] = True
    cfg = EngineConfig(cutting_speed_m_per_s=0.0, pen_limit_m=1.0, history_every=1, **cfg_kw)
    data = springs_data(n, pairs, k, l0=np.ones(n - 1), mass=mass)
    return make_state(x, mass, GEOM, FAR, cfg, fixed=fixed, method=data)


def crossing_times(t, y):
    """Upward zero crossings of y(t), linearly interpolated."""
    s = np.nonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))[0]
    return t[s] - y[s] * (t[s + 1] - t[s]) / (y[s + 1] - y[s])


def test_chain_period_and_energy_over_100_periods():
    n_inner, k, m = 20, 1.0, 1.0
    w1 = 2.0 * math.sqrt(k / m) * math.sin(math.pi / (2 * (n_inner + 1)))  # closed form, mode 1
    period = 2.0 * math.pi / w1
    st = chain(n_inner, k, m)
    run(st, run_block, t_end=100.0 * period)
    h = st.history_dict()
    t, ke, e_int = h["time_s"], h["kinetic_J"], h["internal_J"]
    e0 = ke[0] + e_int[0]
    assert t[-1] >= 100 * period
    # KE = E sin^2(w t) oscillates at 2 w: its crossings of its mean are half a period apart
    tc = crossing_times(t, ke - 0.5 * e0)
    measured = 2.0 * (tc[-1] - tc[0]) / (len(tc) - 1)
    # 0.5 % (issue 4); velocity Verlet's own period error is (w dt)^2 / 24 = 0.07 % here
    assert abs(measured / period - 1.0) < 0.005
    dt = h["dt_s"][1]
    # velocity Verlet conserves a shadow energy: the true energy of a harmonic mode oscillates
    # with relative amplitude (w dt / 2)^2 and does not drift; 10 % margin on that amplitude
    bound = 1.1 * (w1 * dt / 2.0) ** 2
    rel = np.abs(h["residual_J"]) / e0
    assert rel.max() < bound
    # no secular drift: the excursion in the last 10 periods equals that of the first 10
    first = rel[t < 10 * period].max()
    last = rel[t > 90 * period].max()
    assert abs(last - first) < 0.02 * bound
    # the engine's residual is KE + spring energy - E0 (no external work: fixed ends)
    np.testing.assert_allclose(h["residual_J"], ke + e_int - e0, rtol=0, atol=1e-12 * e0)


def oscillator_phase_error(dt, n_periods=10):
    """One node on an anchor spring (x only), started at x = A, v = 0: phase error at the end."""
    k, m, a = 4.0, 1.0, 1e-3
    w = math.sqrt(k / m)
    x = np.array([[a, 0.0]])
    fixed = np.array([[False, True]])
    data = springs_data(1, k_anchor=[[k, 0.0]], x_anchor=np.zeros((1, 2)), mass=[m])
    cfg = EngineConfig(cutting_speed_m_per_s=0.0, pen_limit_m=1.0, dt_fixed_s=dt, history_every=1000)
    st = make_state(x, [m], GEOM, FAR, cfg, fixed=fixed, method=data)
    steps = int(round(n_periods * 2 * math.pi / w / dt))
    run(st, run_block, n_steps=steps)
    phase = math.atan2(-st.v[0, 0] / w, st.x[0, 0])
    exact = w * st.time
    return abs(math.remainder(phase - exact, 2 * math.pi))


def test_integrator_is_second_order():
    period = math.pi  # w = 2
    e1 = oscillator_phase_error(period / 20)
    e2 = oscillator_phase_error(period / 40)
    # velocity Verlet: phase error w t (w dt)^2 / 24 (1 + O((w dt)^2)); at w dt = 0.31 the
    # next term moves the ratio by < 1 %, so 4 +- 0.1 separates order 2 from orders 1 and 3
    assert 3.9 < e1 / e2 < 4.1


def test_mass_scaling_scales_dt_and_reports_added_mass():
    st1 = chain()
    st4 = chain(mass_scale=4.0)
    run(st1, run_block, n_steps=3)
    run(st4, run_block, n_steps=3)
    # uniform scaling by f: the stable step grows by sqrt(f) (wave speed ~ 1/sqrt(rho))
    assert st4.dt == pytest.approx(2.0 * st1.dt, rel=1e-14)
    assert st4.added_mass == pytest.approx(3.0 * 22.0, rel=1e-14)  # (f - 1) * sum m
    assert st1.added_mass == 0.0
    cfg = EngineConfig(mass_scale=4.0, speed_scale=10.0, cutting_speed_m_per_s=0.5)
    assert cfg.effective_speed == pytest.approx(10.0)  # sqrt(4) * 10 * 0.5


def test_nan_injection_stops_with_one_line_diagnosis(tmp_path):
    st = chain(health_every=1)
    st.method["prm"][1:3] = [57, 7]  # NaN into node 7's force at step 57
    with pytest.raises(HealthError) as err:
        run(st, run_block, n_steps=500, block_steps=50, checkpoint_path=tmp_path / "good.npz")
    e = err.value
    msg = e.diagnosis
    assert "\n" not in msg
    assert e.code == H_NONFINITE and e.node == 7 and e.step == 57
    assert "step 57" in msg and "node 7" in msg and "non-finite" in msg and "t = " in msg
    assert "at (" in msg  # the position
    # the last good state is kept: the start of the failing block, all finite
    assert st.step == 50
    assert np.isfinite(st.x).all() and np.isfinite(st.v).all()
    assert np.isnan(e.bad_state.v[7, 0])
    good = EngineState.load(tmp_path / "good.npz")  # the last good state, written
    assert good.step == 50 and np.array_equal(good.x, st.x)
    # without in-block checks the check after the block catches it too
    st2 = chain(health_every=0)
    st2.method["prm"][1:3] = [57, 7]
    with pytest.raises(HealthError) as err2:
        run(st2, run_block, n_steps=500, block_steps=50)
    assert err2.value.code == H_NONFINITE and st2.step == 50


def sliding_scene(**cfg_kw):
    """A spring lattice on a fixed base, the real tool sliding over it with friction while
    indenting it: contact, friction, damping and a variable dt all take part."""
    nx, ny, s = 16, 5, 1.0
    x, pairs = grid(nx, ny, s)
    n = x.shape[0]
    mass = np.ones(n)
    fixed = np.zeros((n, 2), bool)
    fixed[x[:, 1] == 0.0] = True
    offset = np.full(n, 0.5 * s)  # SPH-like offset: the material ends half a spacing out
    geom = tool_geometry(1.0, 25.0, 10.0, 10.0, 10.0)
    d = np.array([1.0, -0.08])
    kw = dict(cutting_speed_m_per_s=0.02, direction=tuple(d), ramp_travel_m=0.2,
              friction_mu=0.3, pen_limit_m=0.5, v_limit_m_per_s=10.0, history_every=5,
              dt_growth=0.01)
    kw.update(cfg_kw)
    cfg = EngineConfig(**kw)
    data = springs_data(n, pairs, 1.0, x=x, mass=mass, alpha=0.02)
    tool_start = (1.0, 4.0 + 0.5 + 0.2)
    return make_state(x, mass, geom, tool_start, cfg, fixed=fixed, offset=offset, method=data)


def test_frictional_sliding_energy_balance():
    st = sliding_scene()
    run(st, run_block, t_end=450.0)
    h = st.history_dict()
    w_ext = h["external_tool_J"][-1]
    assert w_ext > 0
    # every term is computed on its own (contributor energies, per-node work accumulators)
    assert h["friction_J"][-1] > 0.05 * w_ext      # friction dissipates a real share
    assert h["viscous_J"][-1] > 0.0 and h["penalty_J"][-1] > 0.0 and h["internal_J"][-1] > 0.0
    # 1 % (issue 4): the trapezoidal tool work and the exact slip work are second-order
    # consistent with velocity Verlet, so the residual is O(dt^2) of the work
    assert np.abs(h["residual_J"]).max() < 0.01 * w_ext
    terms = (h["kinetic_J"] + h["internal_J"] + h["viscous_J"] + h["penalty_J"] + h["friction_J"]
             + h["contact_damping_J"] - h["external_tool_J"] - h["external_bc_J"])
    np.testing.assert_allclose(h["residual_J"], terms - terms[0], atol=1e-12 * w_ext)


def _run_sliding(threads=None, block_steps=None, block_wall_s=2.0, split=None, via_file=None):
    kw = dict(parallel_min_nodes=0, parallel_chunk_nodes=16)  # force the parallel chunked path
    st = sliding_scene(**kw)
    old = numba.get_num_threads()
    try:
        if threads is not None:
            numba.set_num_threads(threads)
        if split is None:
            run(st, run_block, n_steps=600, block_steps=block_steps, block_wall_s=block_wall_s)
        else:
            run(st, run_block, n_steps=split, block_steps=block_steps)
            st = st.copy()  # stop, then restart from the in-memory state
            if via_file is not None:
                st.save(via_file)
                st = EngineState.load(via_file)
            run(st, run_block, n_steps=600 - split, block_steps=block_steps)
    finally:
        numba.set_num_threads(old)
    return st


def test_bit_identical_threads_blocks_restart(tmp_path):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs NUMBA_NUM_THREADS >= 2")
    ref = _run_sliding(threads=2)
    h_ref = ref.history_array()
    assert h_ref[-1, HCOL["step"]] == 600 and h_ref[-1, HCOL["n_contact"]] > 0
    for other in (
        _run_sliding(threads=1),
        _run_sliding(threads=2, block_steps=7),
        _run_sliding(threads=2, split=233),
        _run_sliding(threads=2, split=233, block_steps=7, via_file=tmp_path / "ck.npz"),
    ):
        h = other.history_array()
        assert h.shape == h_ref.shape
        assert np.array_equal(h, h_ref)           # bit for bit, every column
        assert np.array_equal(other.x, ref.x) and np.array_equal(other.v, ref.v)
        assert np.array_equal(other.ft, ref.ft)


def test_prescribed_velocity_work_balances_energy():
    """Left end of a chain pulled at a prescribed velocity, right end fixed: the work of the
    reaction at the moving end (its own accumulator) equals KE + spring energy."""
    st = chain(n_inner=10, amplitude=0.0)
    st.bc[0, 0] = 1
    st.bc_v[0, 0] = -0.01  # slow against the chain's wave speed (1 spacing per time unit)
    st.v[0, 0] = -0.01
    run(st, run_block, t_end=200.0)
    h = st.history_dict()
    w_bc = h["external_bc_J"][-1]
    stored = h["kinetic_J"][-1] + h["internal_J"][-1]
    # quasi-static closed form: chain stiffness k / 11, stretched by 2 -> 2/11 J (+ ringing)
    assert w_bc > 0 and stored == pytest.approx(0.5 / 11 * (0.01 * st.time) ** 2, rel=0.05)
    # second-order consistent trapezoidal work: residual far under 1 % of the work
    assert np.abs(h["residual_J"]).max() < 0.01 * w_bc
    assert h["Rx_N"][-1] < 0  # the support pulls the end toward -x


def test_tool_ramp_travel_and_speed():
    v, travel = 0.5, 2e-6
    t_ramp = 2 * travel / v
    x = np.array([[0.0, 0.0]])
    data = springs_data(1, k_anchor=[[1.0, 1.0]], mass=[1.0])
    cfg = EngineConfig(cutting_speed_m_per_s=v, ramp_travel_m=travel, dt_fixed_s=t_ramp / 400,
                       pen_limit_m=1.0, history_every=1)
    st = make_state(x, [1.0], GEOM, FAR, cfg, method=data)
    run(st, run_block, n_steps=800)
    h = st.history_dict()
    s = h["tool_x_m"] - FAR[0]
    # closed form of the cosine ramp: s(t) = v/2 (t - T/pi sin(pi t / T)) for t < T, then
    # travel + v (t - T); the midpoint rule is exact to O(dt^2) (1e-5 of the travel here)
    t = h["time_s"]
    exact = np.where(t < t_ramp, 0.5 * v * (t - t_ramp / np.pi * np.sin(np.pi * t / t_ramp)),
                     travel + v * (t - t_ramp))
    np.testing.assert_allclose(s, exact, rtol=0, atol=1e-5 * travel)
    assert h["tool_y_m"][-1] == FAR[1]


def test_mirror_ghosts_and_permutation():
    from cfrpcut.engine.kernels import mirror_ghosts, permute_nodes
    x = np.array([[0.0, 0.1], [1.0, 0.5], [2.0, 3.0], [3.0, -0.1]])
    v = np.array([[1.0, 2.0], [0.0, -1.0], [1.0, 1.0], [0.0, 0.0]])
    gx, gv, gs = np.zeros((4, 2)), np.zeros((4, 2)), np.zeros(4, np.int64)
    ng = mirror_ghosts(x, v, 0.0, 0.0, 0.0, 1.0, 1.0, gx, gv, gs)  # plane y = 0, material y > 0
    assert ng == 2 and list(gs[:2]) == [0, 1]
    np.testing.assert_array_equal(gx[:2], [[0.0, -0.1], [1.0, -0.5]])
    np.testing.assert_array_equal(gv[:2], [[1.0, -2.0], [0.0, 1.0]])
    st = chain()
    st.v[:, 0] = np.arange(st.n_nodes)
    before = st.copy()
    perm = np.random.default_rng(1).permutation(st.n_nodes)
    permute_nodes(st.engine_tuple(), perm)
    np.testing.assert_array_equal(st.x, before.x[perm])
    np.testing.assert_array_equal(st.node_id, perm)
    np.testing.assert_array_equal(st.bc, before.bc[perm])
    permute_nodes(st.engine_tuple(), np.argsort(perm))
    np.testing.assert_array_equal(st.v, before.v)


def test_add_power_is_the_trapezoid_rule():
    from cfrpcut.engine.kernels import add_power
    out, prev = np.zeros(12), np.zeros(1)
    add_power(out, 3, prev, 0, 2.0, 0.0)   # initial call: stores only
    add_power(out, 3, prev, 0, 4.0, 0.5)   # + (2 + 4)/2 * 0.5
    assert out[3] == 1.5 and prev[0] == 4.0


def test_cached_block_loop_runs_in_a_fresh_process():
    """Regression: a block loop loaded from Numba's cache (non-parallel, calling the engine's
    parallel passes) segfaulted in a process that had not started Numba's threads yet; `run`
    starts them (driver.ensure_parallel_runtime). The earlier tests filled the cache."""
    import os
    import subprocess
    import sys
    code = ("import sys; sys.path.insert(0, %r)\n"
            "from test_engine import chain, run, run_block\n"
            "st = chain(); run(st, run_block, n_steps=50); print(st.step)\n"
            % os.path.dirname(__file__))
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    for _ in range(2):  # the second run certainly loads from the cache
        r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        assert r.stdout.strip() == "50"
