"""Short SPH cutting runs end to end (issue 5): the quickstart pipeline on a very small scene.

A 1 µm-spacing workpiece of a few hundred particles (depth of cut 4 µm, 3 µm of cut), the
shipped kernel, h, artificial viscosity and tensile / hourglass control (`tensile_control:
true`: the pair-error control with the plasticity- and direction-aware stiffness of docs/sph.md),
at the four fibre angles θ = 0°, 45°, 90°, 135°, at two others (15°, 165°: fibres nearly along
the cut, crossing the cutting plane at a shallow angle) and once at 0° with the control off. Checked:
no NaN, penetration below half a spacing, Fc > 0 once the tool is in the material, the energy
residual below 5 % of the tool's external work, and bit-identical histories on 1 and 2 threads
(every angle); and, at the largest cfl a case accepts, no motion before contact and the same
residual bound.
"""

import numba
import numpy as np
import pytest

from cfrpcut.config import validate_case
from cfrpcut.config.case import SphMethod
from cfrpcut.engine import layout as L
from cfrpcut.engine.driver import run
from cfrpcut.sph import step as S
from cfrpcut.sph.method import build_model
from stability_support import assert_stable_at_cfl, largest_cfl

SPACING_UM = 1.0

def small_case(theta, tensile_control=False):
    return validate_case({
        "version": 1, "name": f"small{int(theta)}", "dimension": 2,
        "cut": {"depth_um": 4.0, "length_um": 3.0, "start_gap_um": 0.2, "ramp_um": 0.5},
        "workpiece": {"fibre_orientation_deg": theta, "micro_zone_depth_um": 8.0,
                      "ehm_depth_um": 5.0, "ahead_um": 8.0},
        "method": {"kind": "sph", "spacing_um": SPACING_UM, "tensile_control": tensile_control},
        "output": {"history_interval_steps": 10, "n_frames": 0},
    })

def run_small(theta, threads=None, tensile_control=False):
    model = build_model(small_case(theta, tensile_control))
    st = model.state
    old = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        run(st, S.run_block, t_end=model.t_end)
    finally:
        numba.set_num_threads(old)
    return model, st.history_dict()

ANGLES = (0.0, 45.0, 90.0, 135.0, 15.0, 165.0)
TWO_THREADS = numba.config.NUMBA_NUM_THREADS >= 2


@pytest.fixture(scope="module", params=[(a, True) for a in ANGLES] + [(0.0, False)],
                ids=[f"{int(a)}deg" for a in ANGLES] + ["0deg-off"])
def cut(request):
    theta, tc = request.param
    model, h = run_small(theta, threads=2 if TWO_THREADS else 1, tensile_control=tc)
    return theta, model, h, tc

def test_scene_is_small_and_runs_to_the_end(cut):
    theta, model, h, _ = cut
    st = model.state
    assert st.n_nodes < 1000
    assert st.time >= model.t_end
    # the tool travelled the scene's full path (start gap + cut length), overshooting by at
    # most the last step's travel V·dt (the run stops at the first step with t ≥ t_end)
    travel = st.sc[L.S_TOOL_X] - st.sc[L.S_TOOL_X0]
    expected = model.scene.tool_travel_um * 1e-6
    assert expected - 1e-12 <= travel <= expected + st.dt * st.par[L.P_SPEED] * 1.01

def test_no_nan(cut):
    _, model, h, _ = cut
    st = model.state
    assert np.all(np.isfinite(st.x)) and np.all(np.isfinite(st.v))
    assert np.all(np.isfinite(st.method["stress"]))
    for k, a in h.items():
        assert np.all(np.isfinite(a)), k

def test_penetration_below_half_a_spacing(cut):
    _, _, h, _ = cut
    # the penalty contact's static penetration is ~2 % of the spacing at 3 GPa (docs/engine.md);
    # half a spacing is where a particle would pass between the tool and its neighbours
    assert np.max(h["max_penetration_m"]) < 0.5 * SPACING_UM * 1e-6

def test_cutting_force_positive_in_the_material(cut):
    _, model, h, _ = cut
    # once the tool's reference point is a spacing past first contact, the workpiece pushes
    # the tool back (−x): Fc = −F·x ≥ 0 at every history sample and > 0 at nearly all. A
    # fibre breaking (brittle, instantaneous degradation) can relieve the contact for an
    # instant — at 90° one sample in ~300 has no particle in contact — so "nearly all" is
    # ≥ 95 % of the samples; a wrong sign or a tool passing through the material fails both
    inside = h["tool_x_m"] > (model.scene.tool_contact_x_um + SPACING_UM) * 1e-6
    assert inside.sum() > 10
    fc = h["Fc_N"][inside]
    assert np.all(fc >= 0.0)
    assert np.mean(fc > 0.0) >= 0.95
    print(f"Fc in the material: mean {fc.mean() * 1e-3:.3f} N/mm, min {fc.min() * 1e-3:.3f} N/mm")

def test_energy_residual_below_5_percent_of_tool_work(cut):
    _, _, h, _ = cut
    w = h["external_tool_J"][-1] - h["external_tool_J"][0]
    assert w > 0.0
    ratio = np.max(np.abs(h["residual_J"] - h["residual_J"][0])) / w
    print(f"|energy residual|max / tool work = {ratio:.2e}")
    # velocity Verlet with the force parts' work integrated over the same step closes the
    # balance to O(dt²) (equations.term_work_rates); 5 % is the bound, held over the
    # whole history (a residual that swings back by the end would pass a last-sample test)
    assert ratio < 0.05

@pytest.mark.skipif(not TWO_THREADS, reason="needs 2 Numba threads")
def test_bit_identical_on_one_and_two_threads(cut):
    # gathers in a fixed order, serial reductions (docs/sph.md): the thread count changes nothing
    theta, _, h2, tc = cut
    _, h1 = run_small(theta, threads=1, tensile_control=tc)
    for k in h1:
        np.testing.assert_array_equal(h1[k], h2[k], err_msg=k)


# the shipped method, the narrowest kernel with the thinnest fixed layers it allows (2h), and
# no artificial viscosity: at cfl 0.8 the second ran away at 0° and was 26 % off the balance
# at 135°, the third ran away at 0° (docs/sph.md "Time step")
CFL_VARIANTS = {"shipped": {}, "narrow-kernel": {"h_factor": 1.0, "fixed_layers": 2},
                "no-viscosity": {"av_alpha": 0.0}}


@pytest.mark.parametrize("theta", ANGLES)
@pytest.mark.parametrize("variant", list(CFL_VARIANTS))
def test_stable_at_the_largest_cfl_the_config_allows(theta, variant):
    """The cfl range the config accepts must give a stable step (`stability_support`): 0.7.
    The plate is stable to 1.1, but the short cut's balance was 6 % off at 1.0 and θ = 165°,
    and the variants above fail at 0.8."""
    case = small_case(theta, tensile_control=True).model_dump()
    case["method"].update(CFL_VARIANTS[variant])
    assert_stable_at_cfl(validate_case(case), largest_cfl(SphMethod), build_model, S.run_block)


def test_volume_health_counts_collapsed_and_inverted_particles_not_removed_ones():
    """det F is V/V₀: a particle at 0.4 of its volume and an inverted one are collapsed (below
    0.5), one at 0.6 is not, and a removed particle (debris) does not count, however crushed."""
    from cfrpcut.sph.method import volume_health
    F = np.array([np.eye(2), np.diag([0.4, 1.0]), np.diag([0.6, 1.0]), [[0.0, 1.0], [1.0, 0.0]],
                  np.diag([0.01, 1.0])])
    removed = np.array([False, False, False, False, True])
    assert volume_health(F, removed) == {"min_volume_ratio": -1.0, "n_collapsed_particles": 2}
    assert volume_health(F[:3], removed[:3]) == {"min_volume_ratio": 0.4, "n_collapsed_particles": 1}


def test_volume_health_of_a_short_cut_is_its_continuity_density(cut):
    """The continuity density keeps ρ det F = ρ₀ (docs/sph.md), with ρ₀ each particle's
    phase density from the config (Table 1's densities, docs/materials.md), so the smallest
    det F of the run is the smallest ρ₀/ρ: the summary's figure reads the particles' volumes."""
    from cfrpcut.sph.method import volume_health
    from cfrpcut.sph.particles import EHM, FIBRE, MATRIX
    theta, model, h, tc = cut
    d = model.state.method
    mat = small_case(theta, tc).materials
    rho0 = np.select([d["phase"] == MATRIX, d["phase"] == FIBRE, d["phase"] == EHM],
                     [mat.matrix.density_kg_per_m3, mat.fibre.density_kg_per_m3,
                      mat.ehm.density_kg_per_m3], np.nan)
    # det F and ρ are advanced by separate updates (F from ∇v, ρ by the continuity equation
    # with the same ∇v, docs/sph.md "Deformation gradient and density"): their product stays
    # ρ₀ to the roundoff of the ~10⁴ steps (1e-9)
    assert np.allclose(d["rho"] * np.linalg.det(d["F"]), rho0, rtol=1e-9, atol=0.0)
    vh = volume_health(d["F"], d["removed"])
    live = ~d["removed"].astype(bool)
    assert vh["min_volume_ratio"] == pytest.approx(np.min((rho0 / d["rho"])[live]), rel=1e-9)
    assert vh["n_collapsed_particles"] == np.count_nonzero((rho0 / d["rho"] < 0.5) & live)
    print(f"theta={theta}: smallest V/V0 {vh['min_volume_ratio']:.3f}, {vh['n_collapsed_particles']} collapsed")
