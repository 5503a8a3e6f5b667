"""Fibre layout (scene/layout.py): volume fraction per period cell, axis, layer offset, interfaces."""

import math

import numpy as np
import pytest

from cfrpcut.scene import rules
from cfrpcut.scene.layout import FIBRE, MATRIX, FibreLayout

D_UM = 7.5
VF = 0.6
DEPTH_UM = 15.0
SPACING_UM = 1.0
SAMPLE_UM = SPACING_UM / 10.0  # issue 2: sampled ten times finer than the spacing


def layout(dim=2, theta=0.0, offset=0.0, vf=VF):
    return FibreLayout(dimension=dim, theta_deg=theta, fibre_diameter_um=D_UM, volume_fraction=vf,
                       depth_um=DEPTH_UM, layer_offset_um=offset)


def cell_centred(lo, hi, step):
    n = math.ceil((hi - lo) / step - 1e-12)
    return lo + (np.arange(n) + 0.5) * ((hi - lo) / n)


def cell_points(lay, s_values, u_values, z_values=None):
    """Points R + u·a + s·n (+ z·e_z) of the x–y(–z) frame, from the layout's own coordinates."""
    a, n = lay.fibre_axis, lay.fibre_normal
    R = lay.reference_point
    if z_values is None:
        S, U = np.meshgrid(s_values, u_values, indexing="ij")
        p = R[None, :2] + U.ravel()[:, None] * a[None, :2] + S.ravel()[:, None] * n[None, :2]
        return p
    S, U, Z = np.meshgrid(s_values, u_values, z_values, indexing="ij")
    p = R[None, :] + U.ravel()[:, None] * a[None, :] + S.ravel()[:, None] * n[None, :]
    p[:, 2] = Z.ravel()
    return p


@pytest.mark.parametrize("theta", [0.0, 45.0, 90.0, 135.0])
def test_2d_volume_fraction_over_one_period_cell(theta):
    lay = layout(2, theta, offset=1.3)
    P = lay.period_normal_um
    assert P == pytest.approx(12.5)  # D / Vf = 7.5 / 0.6
    # one period normal to the fibres, starting at an arbitrary s (not on a sample-aligned
    # interface, where rounding decides the phase of the sample that lands on it)
    s = cell_centred(0.4137, 0.4137 + P, SAMPLE_UM)
    u = cell_centred(0.0, 5.0, SAMPLE_UM)
    phase = lay.phase_at(cell_points(lay, s, u))
    # 0.5 %: the tolerance. The fibre is exactly 75 of the 125 sample steps wide, so a
    # correct layout gives exactly 75 fibre samples per row; a wrong period (e.g. D/(1 − Vf))
    # or fibre width is off by whole samples (>= 0.8 %)
    assert abs(phase.mean() / VF - 1.0) < 0.005


@pytest.mark.parametrize("theta", [45.0, 90.0, 135.0])
def test_2d_volume_fraction_over_one_period_along_x(theta):
    # the same cell seen as the machine sees it: one period p = P/|sin θ| along x, rows in y
    lay = layout(2, theta)
    px = lay.period_normal_um / abs(math.sin(math.radians(theta)))
    x = cell_centred(3.0137, 3.0137 + px, SAMPLE_UM)
    y = cell_centred(-DEPTH_UM - 12.5, -DEPTH_UM, SAMPLE_UM)
    X, Y = np.meshgrid(x, y)
    phase = lay.phase_at(np.column_stack([X.ravel(), Y.ravel()]))
    # each row of n samples over exactly one period miscounts by < 2 samples (two interfaces);
    # rows have different phases so the mean error is far smaller; 0.5 % is the bound
    assert abs(phase.mean() / VF - 1.0) < 0.005


@pytest.mark.parametrize("theta", [0.0, 45.0, 90.0, 135.0])
def test_3d_volume_fraction_over_one_packing_cell(theta):
    lay = layout(3, theta, offset=-0.7)
    s_cell = rules.square_cell_3d_um(D_UM, VF)
    assert lay.period_normal_um == pytest.approx(s_cell)
    assert s_cell == pytest.approx(D_UM * math.sqrt(math.pi / (4 * VF)))
    # the simulated half-cell strip: s over one period around a fibre axis, 0 <= z <= s/2
    s = cell_centred(lay.layer_offset_um - s_cell / 2, lay.layer_offset_um + s_cell / 2, SAMPLE_UM)
    z = cell_centred(0.0, lay.strip_width_um, SAMPLE_UM)
    u = cell_centred(0.0, 1.0, SAMPLE_UM)
    phase = lay.phase_at(cell_points(lay, s, u, z))
    # 0.5 %: the bound; the lattice-point count of a disc of radius 37.5 samples errs
    # by O(r^(2/3)) ~ 11 of ~4400 samples (0.25 %) at most
    assert abs(phase.mean() / VF - 1.0) < 0.005


def test_fibre_axis_at_45_points_forward_and_up():
    a = layout(2, 45.0).fibre_axis
    assert a[0] > 0 and a[1] > 0 and a[2] == 0.0
    np.testing.assert_allclose(a, [math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=1e-15)
    # 135°: leaning back toward the tool (-x), still up
    b = layout(2, 135.0).fibre_axis
    assert b[0] < 0 and b[1] > 0


@pytest.mark.parametrize("theta", [0.0, 30.0, 90.0, 135.0])
def test_phase_is_constant_along_the_fibre_axis(theta):
    lay = layout(2, theta, offset=0.9)
    rng = np.random.default_rng(1)
    p = rng.uniform([0, -60], [100, 0], size=(500, 2))
    for t in (-17.0, 3.3, 41.0):
        q = p + t * lay.fibre_axis[:2]
        np.testing.assert_array_equal(lay.phase_at(p), lay.phase_at(q))


def test_default_offset_puts_cutting_plane_on_a_fibre_centreline_at_0deg():
    lay = layout(2, 0.0)
    x = np.linspace(0, 100, 11)
    on_plane = np.column_stack([x, np.full_like(x, -DEPTH_UM)])
    assert (lay.phase_at(on_plane) == FIBRE).all()
    half = D_UM / 2
    for dy, expect in ((half - 0.01, FIBRE), (-(half - 0.01), FIBRE), (half + 0.01, MATRIX), (-(half + 0.01), MATRIX)):
        assert lay.phase_at([[10.0, -DEPTH_UM + dy]])[0] == expect


def measured_fibre_edges_along_normal(lay, s_lo, s_hi, step=0.001):
    """Fibre/matrix transitions found by sampling the phase along the line R + s·n."""
    s = np.arange(s_lo, s_hi, step)
    p = lay.reference_point[None, :2] + s[:, None] * lay.fibre_normal[None, :2]
    ph = lay.phase_at(p)
    k = np.nonzero(np.diff(ph))[0]
    return 0.5 * (s[k] + s[k + 1])


@pytest.mark.parametrize("theta", [0.0, 45.0, 90.0, 135.0])
@pytest.mark.parametrize("offset", [2.0, -3.3])
def test_layer_offset_moves_the_pattern_by_the_configured_amount(theta, offset):
    base = measured_fibre_edges_along_normal(layout(2, theta, 0.0), -20, 20)
    moved = measured_fibre_edges_along_normal(layout(2, theta, offset), -20, 20)
    # every edge of the moved pattern is an edge of the base pattern shifted by the offset
    # (within the 1 nm sampling step); compare inside the window where both are defined
    inner = moved[(moved > -15) & (moved < 15)]
    dist = np.min(np.abs(inner[:, None] - (base[None, :] + offset)), axis=1)
    assert dist.max() < 2e-3
    # and the fibre centreline nearest the reference point sits at s = offset
    edges = moved[np.argsort(np.abs(moved - offset))[:2]]
    assert np.mean(edges) == pytest.approx(offset, abs=2e-3)
    assert abs(edges[1] - edges[0]) == pytest.approx(D_UM, abs=2e-3)


def test_layer_offset_in_3d_moves_the_axes():
    lay0, lay1 = layout(3, 90.0, 0.0), layout(3, 90.0, 1.5)
    rng = np.random.default_rng(2)
    p = rng.uniform([0, -40, 0], [60, 0, lay0.strip_width_um], size=(2000, 3))
    shift = 1.5 * lay0.fibre_normal
    np.testing.assert_array_equal(lay1.phase_at(p), lay0.phase_at(p - shift))
    # at 90° n = -x: the fibre axis through R moves to x = -1.5
    assert lay1.phase_at([[-1.5 + 3.7, -DEPTH_UM, 0.0]])[0] == FIBRE
    assert lay1.phase_at([[-1.5 + 3.8, -DEPTH_UM, 0.0]])[0] == MATRIX


def test_3d_fibre_is_a_cylinder_and_mirrors_at_the_strip_planes():
    lay = layout(3, 0.0)
    r = D_UM / 2
    # on the symmetry plane z = 0 the fibre spans ±r about the axis; at height dy the half
    # width in z is sqrt(r² − dy²)
    for dy in (0.0, 2.0, 3.5):
        w = math.sqrt(r * r - dy * dy)
        assert lay.phase_at([[5.0, -DEPTH_UM + dy, w - 1e-6]])[0] == FIBRE
        assert lay.phase_at([[5.0, -DEPTH_UM + dy, w + 1e-6]])[0] == MATRIX
    # the strip's other plane z = s/2 is a mirror: phase(z) == phase(s - z)
    s = lay.period_normal_um
    rng = np.random.default_rng(3)
    p = rng.uniform([0, -40, 0], [60, 0, s / 2], size=(2000, 3))
    q = p.copy()
    q[:, 2] = s - p[:, 2]
    np.testing.assert_array_equal(lay.phase_at(p), lay.phase_at(q))
    # 2-column points in 3D are on z = 0
    np.testing.assert_array_equal(lay.phase_at(p[:, :2]), lay.phase_at(np.column_stack([p[:, :2], 0 * p[:, 0]])))


@pytest.mark.parametrize("theta", [0.0, 45.0, 90.0, 135.0])
def test_interfaces_in_box_are_exactly_where_the_phase_changes(theta):
    lay = layout(2, theta, offset=0.8)
    box = (0.0, 40.0, -45.0, 0.0)
    interfaces = lay.interfaces_in_box(*box)
    x = cell_centred(box[0], box[1], 0.25)
    y = cell_centred(box[2], box[3], 0.25)
    X, Y = np.meshgrid(x, y)
    p = np.column_stack([X.ravel(), Y.ravel()])
    s = lay.normal_coordinate(p)
    order = np.argsort(s)
    s, ph = s[order], lay.phase_at(p[order])
    changes = ph[1:] != ph[:-1]
    idx = np.searchsorted(interfaces, s)
    straddles = idx[1:] != idx[:-1]  # an interface lies between consecutive samples
    np.testing.assert_array_equal(changes, straddles)
    assert len(interfaces) >= 4  # the box spans several periods
    assert np.all(np.diff(interfaces) > 0)


def test_period_along_cut_follows_the_rule():
    assert layout(2, 0.0).period_along_cut_um == pytest.approx(30.0)
    assert layout(2, 90.0).period_along_cut_um == pytest.approx(12.5)
    assert layout(2, 45.0).period_along_cut_um == pytest.approx(12.5 * math.sqrt(2))
    assert layout(2, 135.0).period_along_cut_um == pytest.approx(12.5 * math.sqrt(2))


def test_resolution_errors_name_the_fields():
    assert layout(2, 45.0).resolution_errors(1.0, "method.spacing_um") == []
    errs = layout(2, 45.0).resolution_errors(3.0, "method.spacing_um")
    assert len(errs) == 1 and "matrix layer" in errs[0] and "workpiece.fibre_volume_fraction" in errs[0]
    errs = layout(2, 45.0).resolution_errors(4.0, "method.seed_um")
    assert any("workpiece.fibre_diameter_um" in e and "method.seed_um" in e for e in errs)
    # 3D square packing at 60 %: the gap is s − D = 1.08 µm, below two 1 µm spacings
    errs = layout(3, 90.0).resolution_errors(1.0, "method.spacing_um")
    assert len(errs) == 1 and "minimum fibre gap (1.08 µm)" in errs[0]
    assert layout(3, 90.0).resolution_errors(0.5, "method.spacing_um") == []


def test_volume_fraction_above_the_packing_limit_is_rejected():
    with pytest.raises(ValueError, match="workpiece.fibre_volume_fraction"):
        layout(3, 0.0, vf=0.8)  # square packing holds at most π/4 = 0.785
    layout(2, 0.0, vf=0.8)  # layers can
    with pytest.raises(ValueError, match="dimension"):
        FibreLayout(dimension=1, theta_deg=0, fibre_diameter_um=7.5, volume_fraction=0.6, depth_um=15)
