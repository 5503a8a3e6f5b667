"""Bouncing back / actual depth of cut / recovery on synthetic particle and FE fields."""

import math

import numpy as np
import pytest

from cfrpcut.report.surface import (
    bottom_anchor,
    connected_to,
    damage_depth_um,
    element_components,
    link_components,
    measure_fem,
    measure_sph,
    recovery_converged,
)
from cfrpcut.scene.rules import flank_contact_length_um

S = 1.0  # spacing, µm
TOP = 0.0  # original top surface
DEPTH = 10.0  # depth of cut: the tool's lowest point at y = -10
TOOL_X = 80.0
TOOL_Y = TOP - DEPTH
GAMMA = 10.0  # clearance angle, deg
R_EDGE = 5.0  # edge radius: the expected bouncing back
BOTTOM = -40.0


def block(x0, x1, y_top, y_bottom=BOTTOM, s=S):
    """Square lattice whose material spans [x0, x1] × [y_bottom, y_top]: centres half a
    spacing inside, so the top particle row sits at y_top − s/2."""
    xs = np.arange(x0 + 0.5 * s, x1, s)
    ys = np.arange(y_top - 0.5 * s, y_bottom, -s)
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def workpiece(surface_y, rng=None, jitter=0.0):
    """Machined surface at surface_y behind the tool, uncut material (to TOP) ahead of it."""
    behind = block(0.0, TOOL_X, surface_y)
    ahead = block(TOOL_X, 120.0, TOP)
    pos = np.vstack([behind, ahead])
    if rng is not None:
        pos = pos + rng.uniform(-jitter, jitter, pos.shape)
    return pos


def loose_debris(surface_y):
    """A chip fragment lying 2 spacings above the surface (over and behind the window), powder above."""
    frag = block(10.0, 56.0, surface_y + 2.0 * S + 3.0, surface_y + 2.0 * S)
    powder = np.array([[45.3, surface_y + 9.0], [47.7, surface_y + 12.0], [50.1, surface_y + 7.5]])
    return np.vstack([frag, powder])


def test_flat_surface_known_bouncing_back_ignores_loose_particles():
    rng = np.random.default_rng(0)
    bb = 2.7  # not a multiple of the spacing: the half-spacing offset must be right
    ys = TOOL_Y + bb
    wp = workpiece(ys, rng, jitter=0.01 * S)  # 1 % of a spacing of positional noise
    debris = loose_debris(ys)
    pos = np.vstack([wp, debris])
    anchor = bottom_anchor(pos, 0.75 * S)
    m = measure_sph(pos, S, anchor, tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                    clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
    assert m.valid
    # 0.05 spacing (the brief): the jitter moves the top of a bin by at most 0.01 spacing
    assert m.bouncing_back_um == pytest.approx(bb, abs=0.05 * S)
    assert m.actual_depth_of_cut_um == pytest.approx(DEPTH - bb, abs=0.05 * S)
    # the window ends the flank contact length behind the edge and is 10 µm long
    x_hi = TOOL_X - flank_contact_length_um(R_EDGE, GAMMA)
    assert m.window_um == pytest.approx((x_hi - 10.0, x_hi))
    # the debris does lie in the window: taking every particle as bulk gets a wrong answer
    every = np.ones(pos.shape[0], bool)
    wrong = measure_sph(pos, S, every, tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                        clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE, link_factor=3.5)
    assert wrong.bouncing_back_um > bb + 1.0


def test_centre_without_offset_would_be_half_a_spacing_low():
    # "Where SPH material ends": the top centre row is at surface − s/2
    ys = TOOL_Y + 3.0
    pos = workpiece(ys)
    m = measure_sph(pos, S, bottom_anchor(pos, 0.75), tool_x_um=TOOL_X, tool_y_um=TOOL_Y,
                    top_um=TOP, clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
    assert m.mean_surface_um == pytest.approx(ys, abs=1e-9)
    top_centres = pos[(pos[:, 0] > m.window_um[0]) & (pos[:, 0] < m.window_um[1]), 1].max()
    assert top_centres == pytest.approx(ys - 0.5 * S)


def test_attached_chip_curled_over_surface_is_not_the_surface():
    ys = TOOL_Y + 2.0
    wp = workpiece(ys)
    # a chip still attached to the uncut material at the tool, curled back over the window
    # 2 spacings above the surface: connected to the bulk, but separated by a vertical gap
    riser = block(TOOL_X, TOOL_X + 2.0, 12.0, TOP)
    roof = block(30.0, TOOL_X + 2.0, 14.0, 12.0)
    hang = block(30.0, 32.0, 12.0, ys + 2.0 * S)  # hangs down to 2 s above the surface
    pos = np.vstack([wp, riser, roof, hang])
    anchor = bottom_anchor(pos, 0.75)
    lab = link_components(pos, 1.5 * S)
    assert connected_to(lab, anchor).all()  # one component: connectivity alone cannot tell
    m = measure_sph(pos, S, anchor, tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                    clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
    assert m.bouncing_back_um == pytest.approx(2.0, abs=1e-9)


def test_window_moves_back_when_bouncing_back_exceeds_expected():
    bb = 2.7
    pos = workpiece(TOOL_Y + bb)
    m = measure_sph(pos, S, bottom_anchor(pos, 0.75), tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                    clearance_deg=GAMMA, expected_bouncing_back_um=1.0)
    assert m.bouncing_back_um == pytest.approx(bb, abs=1e-9)
    assert m.window_um[1] == pytest.approx(TOOL_X - flank_contact_length_um(bb, GAMMA))
    # a window reaching before the machined part is flagged
    m2 = measure_sph(pos, S, bottom_anchor(pos, 0.75), tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                     clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE, x_min_um=50.0)
    assert not m2.valid


def frames_recovering(travel):
    """Mean surface per frame for a surface relaxing as A·exp(−x/λ) toward its final height."""
    a, lam = 2.0, 5.0
    heights = TOOL_Y + 3.0 - a * np.exp(-(travel - travel[0]) / lam)
    means = []
    for h in heights:
        pos = np.vstack([workpiece(h), loose_debris(h)])
        m = measure_sph(pos, S, bottom_anchor(pos, 0.75), tool_x_um=TOOL_X, tool_y_um=TOOL_Y,
                        top_um=TOP, clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
        means.append(m.mean_surface_um)
    return np.array(means), heights, a, lam


def test_converged_flag_only_once_stationary():
    travel = np.arange(60.0, 96.0, 1.0)  # one frame per µm of travel
    means, heights, a, lam = frames_recovering(travel)
    assert means == pytest.approx(heights, abs=1e-9)
    flags = [recovery_converged(travel[: k + 1], means[: k + 1]) for k in range(travel.size)]
    # closed form: the change over the last 10 µm at travel x is A e^{-(x-10-x0)/λ}(1 - e^{-10/λ})
    x0 = travel[0]
    expected = [
        (x - x0 >= 10.0) and a * math.exp(-(x - 10.0 - x0) / lam) * (1.0 - math.exp(-10.0 / lam)) < 0.2
        for x in travel
    ]
    assert flags == expected
    assert not any(flags[:21]) and all(flags[21:])  # first converged at 81 µm (x* = 80.8 µm)


def test_converged_needs_the_whole_travel_and_ignores_invalid_frames():
    t = np.array([0.0, 2.0, 4.0, 6.0, 8.0])
    assert not recovery_converged(t, np.zeros(5))  # only 8 µm of travel
    t = np.arange(0.0, 13.0, 1.0)
    s = np.zeros(t.size)
    s[:2] = np.nan
    assert recovery_converged(t, s)  # valid frames from 2 µm, last at 12 µm
    s[2] = np.nan
    assert not recovery_converged(t, s)
    s = np.zeros(t.size)
    s[5] = 0.25  # a jump of 0.25 µm inside the last 10 µm
    assert not recovery_converged(t, s)


def brute_labels(pos, link):
    n = pos.shape[0]
    lab = -np.ones(n, int)
    k = 0
    for i in range(n):
        if lab[i] >= 0:
            continue
        stack = [i]
        lab[i] = k
        while stack:
            j = stack.pop()
            d = np.linalg.norm(pos - pos[j], axis=1)
            for q in np.nonzero((d <= link) & (lab < 0))[0]:
                lab[q] = k
                stack.append(q)
        k += 1
    return lab


def same_partition(a, b):
    pairs = set(zip(a.tolist(), b.tolist()))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


@pytest.mark.parametrize("dim", [2, 3])
def test_link_components_equal_brute_force(dim):
    rng = np.random.default_rng(11 + dim)
    box = 30.0 if dim == 2 else 12.0  # ~3 neighbours within the link: many clusters
    pos = rng.uniform(0.0, box, (400, dim))
    lab = link_components(pos, 1.5)
    ref = brute_labels(pos, 1.5)
    assert same_partition(lab, ref)
    assert lab.max() + 1 == len(set(ref.tolist())) > 1


def test_link_distance_rule():
    # an intact lattice stays one component; a crack of 1.6 spacings splits it
    a = block(0.0, 10.0, 0.0, -5.0)
    b = block(0.0, 10.0, -6.6, -10.0)  # rows at -0.5..-4.5 and -7.1..: gap 2.6 centre to centre
    assert link_components(a, 1.5).max() == 0
    lab = link_components(np.vstack([a, b]), 1.5)
    assert lab.max() == 1
    c = block(0.0, 10.0, -5.4, -10.0)  # gap 1.4 between centres: still linked
    assert link_components(np.vstack([a, c]), 1.5).max() == 0


def quad_mesh(nx, ny, x0, y0, h):
    xs = x0 + h * np.arange(nx + 1)
    ys = y0 + h * np.arange(ny + 1)
    gx, gy = np.meshgrid(xs, ys)
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    el = []
    for j in range(ny):
        for i in range(nx):
            n0 = j * (nx + 1) + i
            el.append([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1])
    return nodes, np.array(el)


def test_fem_surface_by_live_elements():
    h = 1.0
    ys = TOOL_Y + 2.5
    nodes, el = quad_mesh(80, 20, 0.0, ys - 20.0, h)  # top nodes at ys behind the tool
    # a chip piece sitting on the surface, attached through a row of deleted elements
    cnodes, cel = quad_mesh(10, 2, 40.0, ys, h)
    offset = nodes.shape[0]
    pos = np.vstack([nodes, cnodes])
    elements = np.vstack([el, cel + offset])
    alive = np.ones(elements.shape[0], bool)
    alive[el.shape[0]: el.shape[0] + 10] = False  # the chip's bottom row of elements eroded
    # glue the chip's bottom nodes to the surface nodes (shared nodes, as one mesh would be)
    bottom = np.arange(11) + offset
    surf = np.array([np.argmin(np.hypot(nodes[:, 0] - p[0], nodes[:, 1] - p[1])) for p in pos[bottom]])
    remap = np.arange(pos.shape[0])
    remap[bottom] = surf
    elements = remap[elements]
    anchor = bottom_anchor(pos, 0.1)
    m = measure_fem(pos, elements, alive, anchor, element_size_um=h, tool_x_um=TOOL_X, tool_y_um=TOOL_Y,
                    top_um=TOP, clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
    # FE nodes sit on the material boundary: offset 0, exact
    assert m.bouncing_back_um == pytest.approx(2.5, abs=1e-12)
    # with the eroded row alive, the chip is part of the bulk and the surface is 2 h higher
    m_alive = measure_fem(pos, elements, np.ones_like(alive), anchor, element_size_um=h, tool_x_um=TOOL_X,
                          tool_y_um=TOOL_Y, top_um=TOP, clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
    assert m_alive.bouncing_back_um > 2.5 + 0.5
    lab = element_components(pos.shape[0], elements, alive)
    assert lab.max() == 1  # bulk + the loose chip (its bottom row's own nodes are the bulk's)


def test_damage_depth():
    pos = block(0.0, 20.0, -10.0, -40.0)
    damaged = (pos[:, 1] > -22.0) & (pos[:, 0] < 5.0)  # damaged down to the row at -21.5
    bulk = np.ones(pos.shape[0], bool)
    # material of the deepest damaged particle reaches half a spacing below its centre: 22 − 10
    assert damage_depth_um(pos, damaged, bulk, -10.0, 0.5) == pytest.approx(12.0)
    assert damage_depth_um(pos, np.zeros_like(damaged), bulk, -10.0, 0.5) == 0.0


def test_measure_from_a_result_frame_matches_arrays():
    from cfrpcut.report.surface import measure_sph_frame

    bb = 2.7
    pos = np.vstack([workpiece(TOOL_Y + bb), loose_debris(TOOL_Y + bb)])
    frame = {"position_m": pos * 1e-6, "alive": np.ones(pos.shape[0], bool), "tool_x_m": TOOL_X * 1e-6}
    scene = {"tool_start_um": np.array([-25.0, TOOL_Y])}
    attrs = {"resolution_um": S, "clearance_deg": GAMMA, "edge_radius_um": R_EDGE,
             "tool_contact_x_um": -5.0, "depth_um": DEPTH}
    m = measure_sph_frame(frame, scene, attrs)
    assert m.valid and m.bouncing_back_um == pytest.approx(bb, abs=1e-6)
    # the tool from its start and displacement instead of tool_x_m
    frame2 = dict(frame)
    del frame2["tool_x_m"]
    frame2["tool_displacement_m"] = (TOOL_X + 25.0) * 1e-6
    assert measure_sph_frame(frame2, scene, attrs).window_um == pytest.approx(m.window_um)
    # a deleted (not alive) debris fragment changes nothing; the surface particles do
    frame["alive"][: 10] = False
    assert measure_sph_frame(frame, scene, attrs).bouncing_back_um == pytest.approx(bb, abs=1e-6)
