"""The study scripts under studies/ stay runnable: their configs validate and their readings
are the solver's own criteria."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from cfrpcut.config.loading import load_case
from cfrpcut.materials.voigt import principal_extremes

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


def test_push_study_reads_the_fibre_criterion_of_the_solver():
    push = _study("fem_90deg_push")
    rng = np.random.default_rng(3)
    s = np.zeros((200, 6))
    s[:, :4] = rng.normal(scale=2e9, size=(200, 4))      # plane strain: s[4] = s[5] = 0
    want = [max(a / push.XT_PA, -b / push.XC_PA)
            for a, b in (principal_extremes(tuple(row)) for row in s)]
    # same closed form as voigt.principal_extremes' plane branch: equal to round-off
    np.testing.assert_allclose(push.fibre_index(s), want, rtol=1e-12)
