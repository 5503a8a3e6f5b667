"""The study scripts under studies/ stay runnable: their configs validate and their readings
are the solver's own criteria."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from cfrpcut.config.loading import load_case

ROOT = Path(__file__).resolve().parents[1]


def _study(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "studies" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("variant", ["shipped", "elastic"])
def test_push_study_configs_validate(variant):
    push = _study("fem_90deg_push")
    case = load_case(ROOT / push.CONFIG, push.overrides(0.5, variant))
    assert case.materials.fibre.Xt_GPa == case.materials.fibre.Xc_GPa == 100.0
    assert case.workpiece.layer_offset_um == push.OFFSET_UM
    # at 90° the centre lines lie at x = k D/Vf − offset (n = (−1, 0)): the layer read is the
    # k = 0 one, whole inside the workpiece (its start end at x = 0)
    assert push.XC_UM == -case.workpiece.layer_offset_um
    assert push.XC_UM - push.HALF_WIDTH_UM > 0.0
    assert push.HALF_WIDTH_UM == case.workpiece.fibre_diameter_um / 2
    elastic = variant == "elastic"
    assert (case.materials.matrix.yield_MPa > 1000.0) == elastic


def test_push_study_reads_the_fibre_criterion_of_table_1():
    push = _study("fem_90deg_push")
    xt, xc = 3.59e9, 3.0e9                                # Table 1
    s = np.zeros((4, 6))
    s[0, 0] = xt                                          # tension along x at Xt
    s[1, 1] = -xc                                         # compression along y at Xc
    s[2, 3] = 1e9                                         # pure shear: principal ±τ
    s[3, :3] = -2e9                                       # hydrostatic compression
    np.testing.assert_allclose(push.fibre_index(s), [1.0, 1.0, 1e9 / xc, 2e9 / xc], rtol=1e-12)


def test_push_study_reads_the_averaged_criterion_as_the_solver_does():
    """`nonlocal_index` is `fem.nonlocal_fibre`'s reading: a uniform field gives its own f
    everywhere (the cut bell at the edges included) and a deleted (NaN) element none."""
    push = _study("fem_90deg_push")
    c = (np.arange(6) + 0.5) * 0.5
    xx, yy = np.meshgrid(c, c, indexing="ij")
    c0 = np.column_stack([xx.ravel(), yy.ravel()])
    s = np.tile([2.0e9, -0.5e9, 0.0, 0.8e9, 0.0, 0.0], (1, 36, 1))
    s[0, 7] = np.nan
    f = push.nonlocal_index(s, c0, np.full(36, 0.25), 1.2)
    want = push.fibre_index(s[0, :1])[0]
    assert np.isnan(f[0, 7])
    np.testing.assert_allclose(np.delete(f[0], 7), want, rtol=1e-12)


@pytest.mark.parametrize("rung", ["elastic-matrix", "elastic-90", "matrix-cut", "unbreakable-90"])
def test_ladder_rungs_differ_between_the_methods_in_the_method_only(rung):
    """Each rung of the SPH-against-FEM ladder is one case for both methods: the validated
    cases agree in every block but `method` (and the name), so a difference of their forces
    belongs to the method."""
    from cfrpcut.scene.zones import build_scene
    lad = _study("sph_fem_ladder")
    cases = {m: load_case(ROOT / lad.CONFIGS[m], lad.overrides(rung, m, 1.0)) for m in lad.CONFIGS}
    dumps = {m: c.model_dump(exclude={"method", "name"}) for m, c in cases.items()}
    assert dumps["sph"] == dumps["fem"]
    assert cases["sph"].method.spacing_um == cases["fem"].method.seed_um == 1.0
    frac = {m: build_scene(c).micro_fibre_fraction for m, c in cases.items()}
    c = cases["sph"]
    if "matrix" in rung:                                  # no fibre in the micro zone
        assert frac["sph"] == frac["fem"] == 0.0
    else:                                                 # the 90° layers, unbreakable
        assert frac["sph"] > 0.5 and frac["fem"] > 0.5
        assert c.materials.fibre.Xt_GPa == c.materials.fibre.Xc_GPa == 100.0
        assert c.materials.interface.normal_strength_MPa > 1000.0
    assert (c.materials.matrix.yield_MPa > 1000.0) == rung.startswith("elastic")


def test_ladder_reads_a_push_at_its_travels_and_a_cut_over_its_blocks():
    lad = _study("sph_fem_ladder")
    x = np.linspace(0.0, 11.0, 1101)
    push = {"rung": "elastic-90", "travel_um": x, "Fc": 2.0 * x, "Ft": 0.5 * x}
    r = lad.reading(push)
    for at in lad.PUSH_AT_UM:                             # a symmetric mean of a line: its value
        np.testing.assert_allclose(r[at], (2.0 * at, 0.5 * at), rtol=1e-9)
    x = np.linspace(0.0, 40.0, 4001)
    fc = np.where(x < lad.CUT_FROM_UM, 9.0, 1.0 + 0.2 * (np.floor(x / 4.0) % 2))
    cut = {"rung": "matrix-cut", "travel_um": x, "Fc": fc, "Ft": np.zeros_like(x)}
    r = lad.reading(cut)
    # 4 µm blocks from 4 µm on alternating 1.2 / 1.0: nine block means, the entry's 9 N/mm
    # left out, standard error std/√9
    means = 1.0 + 0.2 * (np.arange(1, 10) % 2)
    assert abs(r["Fc"][0] - means.mean()) < 1e-3
    assert abs(r["Fc"][1] - means.std(ddof=1) / 3.0) < 1e-3
    assert r["Ft"] == (0.0, 0.0)


def test_sph_and_fem_push_the_same_elastic_block_with_the_same_force():
    """The ladder's first rung at 2 µm (SPH 15 s, FEM 4 s): the tool pushed 10 µm into the
    elastic matrix block of the 90° scene, no fibre in the micro zone. Both methods solve one
    continuum problem (the same contact, material kernel, free body and fixed faces), so their
    work per travel must agree to within their discretisation errors. Those, measured
    (docs/sph.md "SPH against FEM, ingredient by ingredient"): the FEM's mean Fc over 1-8 µm
    rises by 8 % from 2 to 0.5 µm (5.58 → 6.07 N/mm), the SPH's by 1.5 % from 2 to 1 µm
    (5.92 → 6.01), so at 2 µm they may differ by up to ≈ 10 %; measured 6 %. With the
    SPH's fixed layers inside the workpiece (before 2026-12-25: its free body 6 µm shorter and
    shallower at 2 µm) the SPH was 18 % stiffer, which this fails."""
    lad = _study("sph_fem_ladder")
    res = {m: lad.reading({**lad.run("elastic-matrix", m, 2.0), "rung": "elastic-matrix"})
           for m in ("sph", "fem")}
    fc = {m: r["mean"][0] for m, r in res.items()}
    assert fc["fem"] > 4.0                                # the tool did push the block
    assert abs(fc["sph"] / fc["fem"] - 1.0) < 0.10, fc
