"""Chip morphology classes on synthetic SPH and FE fields (issue 7)."""

import numpy as np
import pytest

from cfrpcut.report.chip import classify, morphology_fem, morphology_sph
from cfrpcut.analysis.surface import bottom_anchor
from cfrpcut.scene.tool import ToolProfile

S = 1.0
TOP, DEPTH = 0.0, 10.0
Y_CUT = TOP - DEPTH
TOOL_X, TOOL_Y = 80.0, Y_CUT  # the tool's lowest point on the cutting plane
TOOL = ToolProfile(edge_radius=5.0, rake_deg=25.0, clearance_deg=10.0, rake_length=40.0, flank_length=40.0)
GEOM = TOOL.geom
BOTTOM = -40.0


def block(x0, x1, y_top, y_bottom, s=S):
    xs = np.arange(x0 + 0.5 * s, x1, s)
    ys = np.arange(y_top - 0.5 * s, y_bottom, -s)
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def workpiece():
    """Base, machined surface behind the tool (3 µm bounced back), uncut material ahead.

    Returns positions and initial positions: the top two rows of the machined surface
    started above the cutting plane (ploughed under the edge), so they must not be chip."""
    base = block(0.0, 120.0, -20.0, BOTTOM)
    behind = block(0.0, TOOL_X - 1.0, Y_CUT + 3.0, -20.0)
    ahead = block(TOOL_X + 15.0, 120.0, TOP, -20.0)
    pos = np.vstack([base, behind, ahead])
    pos0 = pos.copy()
    ploughed = np.zeros(pos.shape[0], bool)
    nb = base.shape[0]
    ploughed[nb: nb + behind.shape[0]] = behind[:, 1] > Y_CUT + 1.0
    pos0[ploughed, 1] = Y_CUT + 0.5
    return pos, pos0, ploughed


def rake_band():
    """Chip on the rake face: its contact layer (0.3–1.4 µm off the tool, above the edge
    fillet) and, above the original top surface, its body (up to 5 µm off the tool)."""
    g = block(55.0, TOOL_X + 14.0, 30.0, TOOL_Y + 5.0)
    phi, _ = TOOL.signed_distance(g, (TOOL_X, TOOL_Y))
    return g[(phi > 0.3) & ((phi < 1.4) | ((phi < 5.0) & (g[:, 1] > TOP + 1.0)))]


def scene(chip_pos):
    pos, pos0, ploughed = workpiece()
    c0 = chip_pos.copy()
    c0[:, 1] = Y_CUT + 5.0  # started above the cutting plane
    return np.vstack([pos, chip_pos]), np.vstack([pos0, c0]), ploughed, pos.shape[0]


def run(chip_pos, masses=None):
    pos, pos0, ploughed, n_wp = scene(chip_pos)
    m = np.ones(pos.shape[0]) if masses is None else masses
    r = morphology_sph(pos0, pos, m, S, bottom_anchor(pos, 0.75), cutting_plane_y_um=Y_CUT, top_um=TOP,
                       tool_x_um=TOOL_X, tool_y_um=TOOL_Y, tool_geom_um=GEOM)
    return r, ploughed, n_wp


def test_classify_thresholds():
    assert classify([1.0]) == "continuous"
    assert classify([0.8, 0.2]) == "continuous"
    assert classify([0.79, 0.21]) == "segmented"
    assert classify([0.1] + [0.09] * 10) == "segmented"
    assert classify([0.099] * 10 + [0.01]) == "powder"
    assert classify([]) == "none"


def test_continuous_chip_on_rake_face_and_ploughed_layer_excluded():
    band = rake_band()
    r, ploughed, _ = run(band)
    assert r.morphology == "continuous"
    assert r.chip_mass == pytest.approx(band.shape[0])  # exactly the band: nothing else
    # the ploughed layer started above the cutting plane and is behind the edge: counted as
    # chip, its 2 rows × 79 particles would be a fragment of > 20 % and break "continuous"
    assert ploughed.sum() / (ploughed.sum() + band.shape[0]) > 0.2


def test_segmented_chip():
    band = rake_band()
    cut = ((band[:, 1] > 3.0) & (band[:, 1] < 5.0)) | ((band[:, 1] > 14.0) & (band[:, 1] < 16.0))
    r, _, _ = run(band[~cut])
    assert r.n_fragments == 3
    assert 0.1 <= r.largest_fraction < 0.8
    assert r.morphology == "segmented"
    assert sum(r.fractions) == pytest.approx(1.0)


def test_powder_chip():
    cl = []
    for i in range(10):
        for j in range(3):
            x, y = 20.0 + 4.0 * i, 45.0 + 4.0 * j  # above the tool, behind the edge
            cl.append(block(x, x + 2.0, y + 2.0, y))  # 2×2 particles, 3 spacings apart
    r, _, _ = run(np.vstack(cl))
    assert r.n_fragments == 30
    assert r.largest_fraction == pytest.approx(1.0 / 30.0)
    assert r.morphology == "powder"


def test_mass_weighting_changes_the_class():
    band = rake_band()
    cut = (band[:, 1] > 12.0) & (band[:, 1] < 14.0)  # two fragments of 56 % and 44 % by count
    chip = band[~cut]
    pos, _, _, n_wp = scene(chip)
    low = chip[:, 1] < 12.0
    r_equal, _, _ = run(chip)
    m = np.ones(pos.shape[0])
    m[n_wp:][low] = 10.0  # the lower fragment made 10× denser: ≥ 80 % of the mass
    r_heavy, _, _ = run(chip, m)
    assert r_equal.morphology == "segmented" and r_heavy.morphology == "continuous"


def test_no_chip():
    r, _, _ = run(np.zeros((0, 2)))
    assert r.morphology == "none" and r.n_fragments == 0


def quad_mesh(nx, ny, x0, y0, h, start=0):
    xs = x0 + h * np.arange(nx + 1)
    ys = y0 + h * np.arange(ny + 1)
    gx, gy = np.meshgrid(xs, ys)
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    el = [[start + j * (nx + 1) + i, start + j * (nx + 1) + i + 1, start + (j + 1) * (nx + 1) + i + 1,
           start + (j + 1) * (nx + 1) + i] for j in range(ny) for i in range(nx)]
    return nodes, np.array(el)


def fem_scene(dead_columns):
    wn, we = quad_mesh(70, 30, 0.0, BOTTOM, 1.0)  # workpiece machined down to y = -10
    cn, ce = quad_mesh(40, 2, 20.0, 45.0, 1.0, start=wn.shape[0])  # chip: 40 × 2 elements
    pos = np.vstack([wn, cn])
    pos0 = pos.copy()
    pos0[wn.shape[0]:, 1] = Y_CUT + 3.0
    el = np.vstack([we, ce])
    alive = np.ones(el.shape[0], bool)
    col = np.arange(ce.shape[0]) % 40
    alive[we.shape[0]:] = ~np.isin(col, dead_columns)
    anchor = bottom_anchor(pos, 0.1)
    return morphology_fem(pos0, pos, np.ones(pos.shape[0]), el, alive, anchor, element_size_um=1.0,
                          cutting_plane_y_um=Y_CUT, top_um=TOP, tool_x_um=TOOL_X, tool_y_um=TOOL_Y, tool_geom_um=GEOM)


def test_fem_classes_by_element_deletion():
    assert fem_scene([]).morphology == "continuous"
    r = fem_scene([20, 32])  # pieces of 21, 12 and 8 node columns out of 41
    assert r.n_fragments == 3
    assert r.fractions == pytest.approx((21 / 41, 12 / 41, 8 / 41))
    assert r.morphology == "segmented"
    r = fem_scene(list(range(1, 40, 2)))  # every other column eroded: 20 single elements
    assert r.n_fragments == 20
    assert r.largest_fraction == pytest.approx(1 / 20)  # the last node column is orphaned
    assert r.morphology == "powder"


def test_result_frame_adapter_and_phase_masses():
    from cfrpcut.materials.data import FIBRE_DENSITY_KG_PER_M3, MATRIX_DENSITY_KG_PER_M3
    from cfrpcut.report.chip import morphology_sph_frame, phase_masses

    assert phase_masses([0, 1]) == pytest.approx([MATRIX_DENSITY_KG_PER_M3, FIBRE_DENSITY_KG_PER_M3])
    band = rake_band()
    cut = (band[:, 1] > 12.0) & (band[:, 1] < 14.0)
    pos, pos0, _, n_wp = scene(band[~cut])
    phase = np.zeros(pos.shape[0], np.int8)
    f0 = {"position_m": pos0 * 1e-6, "phase": phase}
    f1 = {"position_m": pos * 1e-6, "phase": phase, "alive": np.ones(pos.shape[0], bool), "tool_x_m": TOOL_X * 1e-6}
    sc = {"tool_start_um": np.array([-25.0, TOOL_Y]), "tool_geom_um": GEOM}
    attrs = {"resolution_um": S, "cutting_plane_y_um": Y_CUT}
    r = morphology_sph_frame(f0, f1, sc, attrs)
    assert r.morphology == "segmented" and r.n_fragments == 2
    # the lower (smaller) fragment made of fibre: mass-weighted, it becomes the larger one
    chip_low = np.zeros(pos.shape[0], bool)
    chip_low[n_wp:] = pos[n_wp:, 1] < 12.0
    n_lo, n_up = chip_low.sum(), (~cut).sum() - chip_low.sum()
    f1["phase"] = np.where(chip_low, 1, 0).astype(np.int8)
    r2 = morphology_sph_frame(f0, f1, sc, attrs)
    ratio = FIBRE_DENSITY_KG_PER_M3 / MATRIX_DENSITY_KG_PER_M3
    assert r2.largest_fraction == pytest.approx(ratio * n_lo / (ratio * n_lo + n_up), rel=1e-12)
    assert r2.morphology == "segmented"
