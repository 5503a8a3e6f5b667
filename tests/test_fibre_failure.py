"""analysis/fibre_failure.py on synthetic frames: which fibre layers fail first at the
tool's contact and which below the cutting plane (exact by construction: no tolerance)."""

import numpy as np
import pytest

from cfrpcut.analysis.fibre_failure import BELOW_UM, fibre_layers, first_failures_of_frames
from fibre_layers_support import fibre_lattice, sph_frames

PLANE = -15.0
ATTRS = {"fibre_axis": [0.0, 1.0, 0.0], "resolution_um": 1.0, "matrix_gap_um": 5.0,
         "period_along_cut_um": 12.5, "cutting_plane_y_um": PLANE, "tool_contact_x_um": -10.0,
         "depth_um": 15.0}   # the cut's transient ends at x = 5 µm


def _frames(nodes, cells, fibre, deletions, tool_x):
    """Frames with every element alive at first, then `deletions[k]` (a mask) removed from
    frame k on."""
    alive = np.ones(len(cells), bool)
    out = []
    for k, tx in enumerate(tool_x):
        alive = alive & ~deletions.get(k, np.zeros(len(cells), bool))
        out.append({"elements": cells, "element_alive": alive.copy(),
                    "element_phase": fibre.astype(np.int8),   # FIBRE = 1, MATRIX = 0
                    "position_m": nodes * 1e-6, "tool_x_m": tx * 1e-6})
    return out


def test_layers_at_the_contact_and_below_the_plane_are_told_apart():
    nodes, cells, c, fibre = fibre_lattice()
    x, y = c[:, 0], c[:, 1]
    # layers (cell centres 0.5–6.5, 12.5–19.5, 25.5–31.5, 37.5–44.5, 50.5–56.5 µm) cross the
    # plane at 3.5 (the entry: left out), 16, 28.5, 41 and 53.5 µm
    deletions = {
        1: fibre & (x > 37.5) & (x < 39.0) & (y < -37.0),      # 41: 31 µm ahead of the tool (at 10): the far zone, not counted
        2: fibre & (x > 12.5) & (x < 14.0) & (y > -5.0) & (y < -3.0),   # 16: its front face, 11 µm above the plane
        3: fibre & (x > 25.0) & (y > -29.0) & (y < -27.0) & (x < 32.5),  # 28.5: 13 µm below the plane
    }
    tool_x = [0.0, 10.0, 20.0, 30.0, 40.0, 45.0]   # 53.5 is never reached
    lf = first_failures_of_frames(_frames(nodes, cells, fibre, deletions, tool_x), ATTRS)
    assert lf.n_reached == 3                          # 16, 28.5 and 41
    assert lf.n_failed == 2                           # 41 failed only out of reach
    assert np.allclose(lf.crossing_x_um, [16.0, 28.5])
    assert np.allclose(lf.heights_um, [11.0, -13.0])  # medians of the cell centres: −4, −28
    assert lf.share_below == 0.5
    # a later failure within reach is that layer's first: at its top (cells −3.5 to −0.5 µm),
    # not the far one (which would make it 2 of 3 below the plane)
    deletions[4] = fibre & (x > 40.0) & (x < 41.0) & (y > -4.0)   # the tool at 40
    lf = first_failures_of_frames(_frames(nodes, cells, fibre, deletions, tool_x), ATTRS)
    assert lf.n_failed == 3 and lf.heights_um[2] == pytest.approx(13.0) and lf.share_below == pytest.approx(1 / 3)


def test_a_failure_just_under_the_plane_is_at_the_contact():
    nodes, cells, c, fibre = fibre_lattice()
    x, y = c[:, 0], c[:, 1]
    just = fibre & (x > 12.5) & (x < 14.0) & (y < PLANE) & (y > PLANE - 2.0)   # 0.5 and 1.5 µm under it
    lf = first_failures_of_frames(_frames(nodes, cells, fibre, {2: just}, [0.0, 10.0, 20.0]), ATTRS)
    assert lf.heights_um == pytest.approx([-1.0]) and -1.0 > -BELOW_UM and lf.share_below == 0.0


def test_inclined_layers_are_grouped_across_the_fibres():
    a = np.array([np.cos(np.radians(45.0)), np.sin(np.radians(45.0))])
    n = np.array([-a[1], a[0]])
    t = np.arange(0.0, 30.0, 0.7)
    pts = [s * n + u * a for s in (0.0, 0.9, 1.8, 8.0, 8.9) for u in t]   # two bands, 6.2 µm apart
    layer = fibre_layers(np.array(pts), a, gap_um=3.5)
    assert np.array_equal(np.unique(layer[: 3 * t.size]), [0]) and np.array_equal(np.unique(layer[3 * t.size:]), [1])


def test_nothing_to_measure():
    nodes, cells, c, fibre = fibre_lattice()
    fr = _frames(nodes, cells, fibre, {}, [0.0, 30.0])
    assert first_failures_of_frames(fr[:1], ATTRS) is None                       # one frame
    assert first_failures_of_frames(fr, {**ATTRS, "fibre_axis": [1.0, 0.0, 0.0]}) is None   # θ = 0
    assert first_failures_of_frames([{k: v for k, v in f.items() if k != "element_phase"} for f in fr],
                                    ATTRS) is None
    # FEM frames without element_alive: not read as SPH particles from their node phase and damage
    nodal = [{**{k: v for k, v in f.items() if k != "element_alive"}, "phase": np.ones(len(nodes), np.int8),
              "damage": np.ones(len(nodes))} for f in fr]
    assert first_failures_of_frames(nodal, ATTRS) is None
    lf = first_failures_of_frames(fr, ATTRS)       # 16 and 28.5 reached, none failed
    assert lf.n_reached == 2 and lf.n_failed == 0 and np.isnan(lf.share_below)


def test_the_tool_x_from_its_displacement_and_the_scene():
    """Frames written without `tool_x_m` (older files) give the tool's x as the scene's start
    + `tool_displacement_m`, the same layers as with it."""
    nodes, cells, c, fibre = fibre_lattice()
    x, y = c[:, 0], c[:, 1]
    fr = _frames(nodes, cells, fibre, {2: fibre & (x > 12.5) & (x < 14.0) & (y > -5.0) & (y < -3.0)},
                 [0.0, 10.0, 20.0])
    old = [{**{k: v for k, v in f.items() if k != "tool_x_m"}, "tool_displacement_m": f["tool_x_m"] + 5e-6}
           for f in fr]
    lf = first_failures_of_frames(old, ATTRS, scene={"tool_start_um": [-5.0, PLANE]})
    assert lf.n_reached == 1 and lf.heights_um == pytest.approx([11.0])


def test_sph_particles_damaged_at_the_contact_and_below_the_plane():
    """The same layers as particles (at the cells' centres): a fibre particle fails when it is
    damaged or removed; matrix damage does not count."""
    _, _, c, fibre = fibre_lattice()
    x, y = c[:, 0], c[:, 1]
    damaged = {
        1: ~fibre & (y < -20.0),                                         # matrix: not a fibre failure
        2: fibre & (x > 12.5) & (x < 14.0) & (y > -5.0) & (y < -3.0),    # 16: 11 µm above the plane
        3: fibre & (x > 25.0) & (x < 32.5) & (y > -29.0) & (y < -27.0),  # 28.5: 13 µm below it
    }
    removed = {4: fibre & (x > 40.0) & (x < 41.0) & (y > -2.0)}          # 41: debris off its top
    lf = first_failures_of_frames(sph_frames(c, fibre, damaged, [0.0, 10.0, 20.0, 30.0, 45.0], removed),
                                  ATTRS)
    assert lf.n_reached == 3 and lf.n_failed == 3
    assert np.allclose(lf.heights_um, [11.0, -13.0, 14.0]) and lf.share_below == pytest.approx(1 / 3)
    # an SPH frame without the damage field measures nothing
    fr = [{k: v for k, v in f.items() if k != "damage"} for f in sph_frames(c, fibre, damaged, [0.0, 30.0])]
    assert first_failures_of_frames(fr, ATTRS) is None
