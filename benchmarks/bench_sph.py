"""Throughput of the full 2D SPH step of a cutting run (issue 5, "Must show"): the jitted block
loop `sph.step.run_block` — engine integrator (velocity Verlet, tool contact and friction,
fixed layers, energies) + the SPH contributor `sph.step.sph_rhs` (neighbour maintenance,
kinematics, F and ρ, the shared material kernels of the matrix (J2 + damage), fibre and EHM
phases, forces with viscosity and the hourglass control, stable step) — one RHS evaluation per
step.

    NUMBA_NUM_THREADS=2 python benchmarks/bench_sph.py [--length 640 --steps 200 --h 1.3]

The scene is a real cutting scene, `configs/sph-2d-0deg.yaml` (1 µm spacing, the shipped
numerics, h = 1.3 spacings) built by `sph.method.build_model`, with a longer cut (--length µm,
default 640: ≈ 50 000 particles) and the tool starting at first contact (cut.start_gap_um = 0)
so that contact is active. Only the cut length and the start gap differ from the shipped
config; --h overrides method.h_factor.

Prints, for each h and thread count: particles, the phase counts, mean neighbours (within the
list radius 2h + skin and within the support 2h), particle-steps/s, RHS evaluations/s
(= steps/s), list rebuilds in the timed steps, the process CPU time per particle-step, and the
1-minute load average before and after. JIT compilation and a warm-up of --warm steps are
excluded; the best of --repeat timed runs is printed (the machine is shared: figures under load
are lower bounds). The block loop is called directly (the driver's per-block state copy and
health check, once per ~2 s block in a run, are not part of the step). --profile also times
each pass of sph_rhs separately (lists, kinematics, deformation, material, rhs, dt) and the
engine's part (the step minus sph_rhs).
"""

import argparse
import os
import time

# GNU OpenMP threads spin while waiting; on a shared, oversubscribed machine that halves the
# 2-thread throughput (measured 2.5e5 vs 4.8e5 particle-steps/s). Must be set before numba's
# first parallel call; an explicit setting in the environment wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402
import numpy as np  # noqa: E402

from cfrpcut.config.loading import load_case  # noqa: E402
from cfrpcut.engine import layout as L  # noqa: E402
from cfrpcut.engine.driver import ensure_parallel_runtime  # noqa: E402
from cfrpcut.sph import step as S  # noqa: E402
from cfrpcut.sph.method import build_model  # noqa: E402

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "configs",
                      "sph-2d-0deg.yaml")


def build(length_um, h_factor):
    case = load_case(CONFIG, {"cut.length_um": length_um, "cut.start_gap_um": 0.0,
                              "method.h_factor": h_factor})
    model = build_model(case)
    st = model.state
    st.isc[L.I_STEP_END] = np.iinfo(np.int64).max
    st.sc[L.S_T_END] = np.inf
    return model, st


def advance(st, E, data, n):
    hist = np.zeros((n // max(int(st.isc[L.I_HIST_EVERY]), 1) + 2, L.NHIST))
    st.isc[L.I_HIST_N] = 0
    done = S.run_block(E, data, n, hist)
    if done != n or st.isc[L.I_FAIL] != L.H_OK:
        raise RuntimeError(f"block stopped after {done} of {n} steps (fail code "
                           f"{int(st.isc[L.I_FAIL])})")


def in_support(st, h):
    md = st.method
    nnz = int(md["ist"][S.I_NNZ])
    start, nbr, x = md["start"], md["nbr"][:nnz], st.x
    i = np.repeat(np.arange(st.n_nodes), np.diff(start))
    d2 = ((x[i] - x[nbr]) ** 2).sum(1)
    return float(np.count_nonzero(d2 < 4 * h * h)) / st.n_nodes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--length", type=float, default=640.0, help="cut length, µm")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warm", type=int, default=20)
    ap.add_argument("--h", type=float, nargs="*", default=[1.3])
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    ensure_parallel_runtime()
    print(f"load average (1 min) {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"scene configs/sph-2d-0deg.yaml, cut {a.length:g} µm, tool from first contact")
    print(f"{'h/dx':>5} {'thr':>3} {'particles':>9} {'nbr(list)':>9} {'nbr(2h)':>7} "
          f"{'p-steps/s':>10} {'rhs/s':>7} {'p-steps/cpu-s':>13} {'rebuilds':>8} {'load':>9}")
    for hf in a.h:
        for nt in a.threads:
            numba.set_num_threads(min(nt, numba.config.NUMBA_NUM_THREADS))
            model, st = build(a.length, hf)
            E, data = st.engine_tuple(), st.data()
            advance(st, E, data, a.warm)            # JIT (or cache load) + warm-up
            wall = cpu = np.inf
            b0 = int(st.method["ist"][S.I_BUILDS])
            l0 = os.getloadavg()[0]
            for _ in range(a.repeat):
                t0 = time.perf_counter()
                c0 = time.process_time()
                advance(st, E, data, a.steps)
                wall = min(wall, time.perf_counter() - t0)
                cpu = min(cpu, time.process_time() - c0)
            rebuilds = (int(st.method["ist"][S.I_BUILDS]) - b0) / a.repeat
            n = st.n_nodes
            nbr_list = float(st.method["ist"][S.I_NNZ]) / n
            print(f"{hf:5.2f} {numba.get_num_threads():3d} {n:9d} {nbr_list:9.1f} "
                  f"{in_support(st, model.params.h):7.1f} {n * a.steps / wall:10.3e} "
                  f"{a.steps / wall:7.1f} {n * a.steps / cpu:13.3e} {rebuilds:8.1f} "
                  f"{l0:4.2f}/{os.getloadavg()[0]:4.2f}", flush=True)
            if a.profile:
                profile(st, E, data, model.params, a.steps)


def profile(st, E, data, params, steps):
    """Wall time per call of each pass of sph_rhs, called one by one on the current state
    (on scratch copies where a pass updates its inputs), best of max(5, steps/10) calls."""
    from cfrpcut.sph import equations as eq
    from cfrpcut.sph.gradient import kinematics
    from cfrpcut.sph.timestep import stable_dt
    d = dict(zip(S.DATA_FIELDS, data))
    prm, ist = d["prm"], d["ist"]
    x, v, f = E[0], E[1], E[2]
    h, kind, dt = prm[S.P_H], int(prm[S.P_KIND]), float(st.dt)
    assert dt > 0.0
    nb = d["nbr"][:ist[S.I_NNZ]]
    sc = {k: d[k].copy() for k in ("F", "F_hg", "rho", "stress", "shat", "mstate", "fstate",
                                   "fterm", "vol", "ist")}
    f2 = f.copy()
    F_ref = d["F_hg"] if prm[S.P_HG_RESET] > 0.0 else d["F"]
    import inspect
    if "k_hg" in inspect.signature(S.hourglass_dt.py_func).parameters:
        def hg_dt():    # K_i gathered by rhs_dir (below, into sc["vol"])
            return S.hourglass_dt(d["m_phys"], sc["vol"], prm[S.P_CFL])
    else:
        def hg_dt():    # the separate neighbour pass
            return S.hourglass_dt(x, d["x_ref"], d["m_phys"], d["rho"], d["e_hg"], d["start"],
                                  nb, h, kind, prm[S.P_TC_COEF], prm[S.P_CFL], sc["vol"])
    rhs_args = (() if "k_hg" not in inspect.signature(eq.rhs_dir.py_func).parameters
                else (sc["vol"], d["eps_pair"]))
    lists_args = (d["removed"],) if "removed" in d else ()
    passes = {
        "lists (check)": lambda: S.maintain_lists(x, d["x_build"], d["start"], d["nbr"],
                                                  prm[S.P_R_LIST], prm[S.P_SKIN], ist, False, *lists_args),
        "lists (rebuild)": lambda: S.maintain_lists(x, d["x_build"], d["start"], d["nbr"],
                                                    prm[S.P_R_LIST], prm[S.P_SKIN], sc["ist"],
                                                    True, *lists_args),
        "kinematics": lambda: kinematics(x, v, d["vol"], d["start"], nb, h, kind,
                                         prm[S.P_LAM_FLOOR], d["lc"], d["gradv"]),
        "deformation (F, F_hg)": lambda: (eq.update_deformation(sc["F"], sc["rho"], d["gradv"], dt),
                                          eq.update_deformation(sc["F_hg"], sc["rho"], d["gradv"],
                                                                dt)),
        "material": lambda: S.material_update(d["F_old"], d["F"], sc["stress"], sc["shat"],
                                              sc["mstate"], sc["fstate"], d["phase"],
                                              d["m_phys"], d["rho"], d["props_fibre"],
                                              d["props_matrix"], d["props_ehm"], d["w_pl"],
                                              d["w_dmg"], d["bad"], d["release"],
                                              prm[S.P_RELEASE_STEPS], prm[S.P_UNILATERAL]),
        "rhs (forces)": lambda: eq.rhs_dir(x, v, d["m_phys"], d["rho"], d["stress"], d["lc"],
                                           d["gradv"], d["c"], d["start"], nb, h, kind,
                                           prm[S.P_ALPHA], prm[S.P_BETA], prm[S.P_ETA],
                                           int(prm[S.P_AV_MODE]), int(prm[S.P_TC_MODE]),
                                           prm[S.P_TC_COEF], int(prm[S.P_TS_N]), prm[S.P_W_DP],
                                           d["x_ref"], F_ref, d["e_hg"], d["hg_shape"],
                                           prm[S.P_HG_DIR] > 0.0, prm[S.P_AV_DIR] > 0.0, f2,
                                           sc["fterm"],
                                           d["p_stress"], d["p_visc"], d["p_ts"], *rhs_args),
        "stable dt (+hourglass)": lambda: (stable_dt(h, d["c"], v, d["accel"], prm[S.P_ALPHA],
                                                     prm[S.P_BETA], prm[S.P_CFL],
                                                     prm[S.P_CFL_A]),
                                           hg_dt()),
    }
    n = st.n_nodes
    reps = max(5, steps // 10)
    total = 0.0
    for name, fn in passes.items():
        fn()
        best = np.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
        if name != "lists (rebuild)":
            total += best
        print(f"    {name:24s} {best * 1e3:8.3f} ms/call  {best / n * 1e9:7.1f} ns/particle",
              flush=True)
    t0 = time.perf_counter()
    advance(st, E, data, reps)
    step = (time.perf_counter() - t0) / reps
    print(f"    {'full step':24s} {step * 1e3:8.3f} ms/step; the passes above (without the "
          f"rebuild) {total * 1e3:.3f} ms; the rest (engine, sums, rebuilds) "
          f"{(step - total) * 1e3:.3f} ms (mean, not best: includes the load)", flush=True)


if __name__ == "__main__":
    main()
