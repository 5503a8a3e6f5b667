"""The FEM cutting step of a shipped config, kernel by kernel: where a step's time goes.

Builds `configs/fem-2d-<θ>deg.yaml` (default 135°, the slowest), runs it `--into` steps into
the cut (so that elements have been deleted, interfaces have failed and self-contact pairs
exist), then times, each on that same state (best of `--repeat` rounds of `--calls` calls, µs
per call):

* the whole step (`fem.step.run_block`, one step per call: the FEM right-hand side plus the
  engine's begin/finish with the tool contact), also given as element-steps/s;
* the parts of the FEM right-hand side (`fem_rhs`): the element pass (`element_update`), the
  element forces (`internal_forces`), the cohesive forces, the gather, the tie, the
  self-contact and the final node pass (`apply_forces`, `power5`).

The parts are called with the step's own arrays, repeatedly on the same positions: they
accumulate energies that are not used afterwards (the state is a copy). The right-hand side
as a whole is not timed alone: called repeatedly on one state it would delete, fail and
rebuild differently from a step. JIT warm-up excluded (every function is called once first).
The parts' sum need not equal the whole step: a part timed alone starts with its data in
cache.

    NUMBA_NUM_THREADS=2 python benchmarks/bench_fem_cut_kernels.py [--theta 135 --into 40000]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import numba  # noqa: E402
import numpy as np  # noqa: E402

from cfrpcut.config.loading import load_case  # noqa: E402
from cfrpcut.engine import layout as L  # noqa: E402
from cfrpcut.engine.driver import run  # noqa: E402
from cfrpcut.fem import step as S  # noqa: E402
from cfrpcut.fem.cohesive import cohesive_forces  # noqa: E402
from cfrpcut.fem.method import build_model  # noqa: E402
from cfrpcut.fem.self_contact import B_BUILDS, B_NACT, B_NN, B_VALID, self_contact_forces  # noqa: E402
from cfrpcut.fem.tie import tie_gather  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def best_us(fn, calls, repeat):
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


@numba.njit
def _noop(*args):
    return 0


def kernel_us(fn, args, calls, repeat):
    """µs per call of fn(*args) less the cost of passing the same arguments from Python (a
    jitted no-op with them: unboxing ~100 arrays costs about as much as a small kernel)."""
    return (best_us(lambda: fn(*args), calls, repeat)
            - best_us(lambda: _noop(*args), calls, repeat))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--theta", type=int, default=135, choices=(0, 45, 90, 135))
    ap.add_argument("--into", type=int, default=40000, help="steps run before timing")
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    case = load_case(ROOT / "configs" / f"fem-2d-{a.theta}deg.yaml")
    st = build_model(case).state
    t0 = time.perf_counter()
    run(st, S.run_block, n_steps=a.into)
    into_s = time.perf_counter() - t0
    d = st.method
    D = st.data()
    E = st.engine_tuple()
    x, sc, isc = E[0], E[22], E[23]
    dt = float(sc[L.S_DT])
    n_el = int(d["quads"].shape[0])
    book = d["sc_book"]
    print(f"θ = {a.theta}°, {n_el} elements, {x.shape[0]} nodes, {a.into} steps in "
          f"({into_s:.1f} s with the compile), travel {st.time * st.effective_speed * 1e6:.1f} µm, "
          f"{int(np.count_nonzero(d['alive'] <= 0))} deleted, {numba.get_num_threads()} thread(s); "
          f"self-contact: {int(book[B_NN])} exposed nodes, {int(book[B_NACT])} with candidates, "
          f"{int(book[B_BUILDS])} list builds so far ({a.into / max(int(book[B_BUILDS]), 1):.0f} steps each)")
    hist = np.zeros((1, st.history_array().shape[1] if st.history else 64))
    snap = st.copy()
    isc[L.I_STEP_END] = np.iinfo(np.int64).max
    sc[L.S_T_END] = np.inf
    b0 = st.step
    builds0 = int(book[B_BUILDS])
    per = 50                      # steps per call of the block loop
    t_whole = best_us(lambda: S.run_block(E, D, per, hist), max(a.calls // per, 2), a.repeat) / per
    builds = int(book[B_BUILDS]) - builds0
    n_whole = st.step - b0
    st.assign(snap)
    d = st.method
    D = st.data()
    E = st.engine_tuple()
    x, v, f, active = E[0], E[1], E[2], E[6]
    rows = [(f"whole step (run_block, {per} steps a call)", t_whole)]
    c, r = a.calls, a.repeat
    m = n_el
    part = np.empty((S.nblocks(m), 4))
    g = [d[k] for k in ("quads", "b0", "b", "area", "lchar")]
    rows.append(("  element_update", kernel_us(S.element_update, (
        x, v, *g, d["F_old"].copy(), d["F"], d["fe_s"], dt, d["w_el"], d["alive"], d["phase"],
        d["shat"], d["mstate"], d["fstate"], d["props_fibre"], d["props_matrix"], d["props_ehm"],
        d["stress"], d["failed"], d["wp_el"], part), c, r)))
    part_dt = np.empty((S.nblocks(m), 1))
    prm = d["prm"]
    rows.append(("  internal_forces", kernel_us(S.internal_forces, (
        x, v, d["quads"], d["b"], d["stress"], d["gamma0"], d["k_hg"], d["c_hgv"], d["alive"], d["area"],
        d["area0"], d["rho0"], d["c_el"], prm[S.P_BULK_Q1], prm[S.P_BULK_Q2], prm[S.P_HAS_BULK] > 0.0,
        d["fe_s"], d["fe"], d["fe_q"], d["e_hg"], d["p_hgv"], d["ev"], dt, d["w_el"], d["lchar"], part_dt),
        c, r)))
    if d["cnodes"].shape[0]:
        rows.append(("  cohesive_forces", kernel_us(cohesive_forces, (x,) + tuple(d[k] for k in (
            "cnodes", "cstate", "cprops", "calive", "cw2_0", "fc", "ctrac", "cdw", "cw2")), c, r)))
    rows.append(("  gather4", kernel_us(S.gather4, tuple(d[k] for k in (
        "fe_s", "fe", "fe_q", "ptr", "inc_e", "inc_c", "fc", "cptr", "cinc_e", "cinc_c", "f_s", "f_h",
        "f_q", "f_c")), c, r)))
    ts = d["t_slaves"]
    if ts.shape[0]:
        rows.append(("  tie_gather (one of four)", kernel_us(tie_gather, (
            d["f_s"], ts, d["t_mptr"], d["t_mnodes"], d["t_mslave"], d["t_mweight"]), c, r)))
    if prm[S.P_SC_ON] > 0.0:
        sc_args = (x, d["m_in"], d["m_phys"], prm[S.P_SC_DT_REF], prm[S.P_SC_PEN_C], prm[S.P_SC_GMAX],
                   prm[S.P_SC_SKIN], prm[S.P_SC_CELL]) + tuple(d[k] for k in (
                       "sc_edges", "sc_owner", "sc_across", "sc_bond", "quads", "ptr", "inc_e", "alive",
                       "calive", "sc_ex", "sc_mark", "sc_pair", "sc_g0", "sc_ge", "sc_book", "sc_touched",
                       "sc_paired", "sc_nodes", "sc_xref", "sc_act", "sc_vptr", "sc_vlist", "sc_refd",
                       "f_sc"))
        rows.append(("  self_contact_forces", kernel_us(self_contact_forces, sc_args, c, r)))

        def rebuild(*args):
            d["sc_book"][B_VALID] = 0
            return self_contact_forces(*args)
        rows.append(("    … with its lists rebuilt", kernel_us(rebuild, sc_args, c, r)))
    part_p = np.empty((S.nblocks(x.shape[0]), S.NKIND))
    rows.append(("  power5", kernel_us(S.power5, (d["f_s"], d["f_h"], d["f_q"], d["f_c"], d["f_sc"], v,
                                                  part_p), c, r)))
    rows.append(("  apply_forces", kernel_us(S.apply_forces, (
        f.copy(), d["f_s"], d["f_h"], d["f_q"], d["f_c"], d["f_sc"], v, d["node_live"], active, part_p),
        c, r)))
    for name, us in rows:
        print(f"{name:<40s} {us:9.1f} µs")
    print(f"element-steps/s (whole step): {n_el / (t_whole * 1e-6):.3g}; list builds in the "
          f"whole-step timing: {builds} in {n_whole} steps")


if __name__ == "__main__":
    main()
