"""Bouncing back / actual depth of cut / recovery / damage depth on synthetic particle and FE
fields (cfrpcut.analysis.surface), and the run-time
monitor that applies them to the frames of a run (cfrpcut.analysis.monitor)."""

import math

import numpy as np
import pytest

from cfrpcut.analysis.surface import (
    bottom_anchor,
    connected_to,
    damage_depth_um,
    damage_depths_um,
    element_components,
    link_components,
    measure_fem,
    measure_sph,
    recovery_converged,
    recovery_drift,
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


def test_surface_origin_is_where_the_window_top_started():
    # the top row behind the tool is material that started 1.5 µm above the cutting plane (it
    # went under the edge), the rest started below it, the loose debris far above: the origin
    # is the top row's, whatever the debris, and NaN without start heights
    ys = TOOL_Y + 2.0
    wp, debris = workpiece(ys), loose_debris(ys)
    pos = np.vstack([wp, debris])
    start = np.full(pos.shape[0], -3.0)
    start[: wp.shape[0]][(wp[:, 0] < TOOL_X) & np.isclose(wp[:, 1], ys - 0.5 * S)] = 1.5
    start[wp.shape[0]:] = 8.0
    kw = dict(tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP, clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
    anchor = bottom_anchor(pos, 0.75 * S)
    m = measure_sph(pos, S, anchor, start_heights=start, **kw)
    assert m.valid and m.origin_um == pytest.approx(1.5, abs=1e-12)
    assert math.isnan(measure_sph(pos, S, anchor, **kw).origin_um)
    # where the top row is missing from the first two of the window's five bins (2 spacings
    # wide), their top is the row below (−3): the origin is the mean over the bins
    lo, hi = m.window_um
    assert m.n_bins == 5 and hi - lo == pytest.approx(10.0 * S)
    gone = (pos[:, 0] >= lo) & (pos[:, 0] < lo + 4.0 * S) & np.isclose(start, 1.5)
    m2 = measure_sph(pos[~gone], S, anchor[~gone], start_heights=start[~gone], **kw)
    assert m2.window_um == pytest.approx(m.window_um)
    assert m2.origin_um == pytest.approx((2 * -3.0 + 3 * 1.5) / 5, abs=1e-12)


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


def test_chip_curled_over_surface_stays_out_when_the_walk_crosses_gaps_over_workpiece():
    # the same scene with the uncut mask: the chip started above the cutting plane
    ys = TOOL_Y + 2.0
    wp = workpiece(ys)
    chip = np.vstack([block(TOOL_X, TOOL_X + 2.0, 12.0, TOP), block(30.0, TOOL_X + 2.0, 14.0, 12.0),
                      block(30.0, 32.0, 12.0, ys + 2.0 * S)])
    pos = np.vstack([wp, chip])
    uncut = np.r_[np.ones(wp.shape[0], bool), np.zeros(chip.shape[0], bool)]
    m = measure_sph(pos, S, bottom_anchor(pos, 0.75), tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                    clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE, uncut=uncut)
    assert m.bouncing_back_um == pytest.approx(2.0, abs=1e-9)


def test_layer_lifted_over_a_subsurface_crack_is_the_surface():
    # a crack one particle row high, 6 µm below the machined surface, under the whole window;
    # the layer above it stays attached to the uncut material near the tool
    bb = 2.7
    ys = TOOL_Y + bb
    y_crack = ys - 6.0
    pos = workpiece(ys)
    row = (np.abs(pos[:, 1] - (y_crack - 0.5 * S)) < 0.25 * S) & (pos[:, 0] < TOOL_X - 5.0)
    pos = pos[~row]
    anchor = bottom_anchor(pos, 0.75)
    assert connected_to(link_components(pos, 1.5 * S), anchor).all()
    uncut = np.ones(pos.shape[0], bool)  # all of it stayed below the cutting plane
    m = measure_sph(pos, S, anchor, tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                    clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE, uncut=uncut)
    assert m.bouncing_back_um == pytest.approx(bb, abs=1e-9)
    # without it the walk ends at the crack: the lower crack face, one row under the crack
    crack_face = measure_sph(pos, S, anchor, tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                             clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE)
    assert crack_face.mean_surface_um == pytest.approx(y_crack - S, abs=1e-9)
    # a layer of mostly chip material (above the cutting plane at the start) ends the walk
    top_layer = pos[:, 1] > y_crack
    mostly_chip = uncut & ~(top_layer & (pos[:, 1] > y_crack + 2.0 * S))
    m2 = measure_sph(pos, S, anchor, tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                     clearance_deg=GAMMA, expected_bouncing_back_um=R_EDGE, uncut=mostly_chip)
    assert m2.mean_surface_um == pytest.approx(y_crack - S, abs=1e-9)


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


def sloped(slope):
    """Machined surface rising away from the edge: y = TOOL_Y + 0.5 + slope (TOOL_X − x)."""
    cols = [block(x, x + S, TOOL_Y + 0.5 + slope * (TOOL_X - x)) for x in np.arange(0.0, TOOL_X, S)]
    return np.vstack(cols + [block(TOOL_X, 120.0, TOP)])


@pytest.mark.parametrize("slope, settles", [(0.05, True), (0.2, False)])
def test_window_is_a_flank_contact_length_behind_the_edge_or_not_valid(slope, settles):
    # bb = 0.5 + slope (L_f(bb) + W/2) with L_f = bb / tan γ: the re-placements converge while
    # slope < tan γ = 0.176 and run away above it (the window would chase the surface forever)
    pos = sloped(slope)
    m = measure_sph(pos, S, bottom_anchor(pos, 0.75), tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP,
                    clearance_deg=GAMMA, expected_bouncing_back_um=0.5)
    assert m.valid == settles
    if settles:  # its end lies a flank contact length of its own bouncing back behind, ± one bin
        bin_um = 2.0 * S
        assert m.window_um[1] <= TOOL_X - flank_contact_length_um(m.bouncing_back_um, GAMMA) + bin_um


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
    t = np.arange(0.0, 20.0, 1.0)
    s = np.zeros(t.size)
    assert recovery_converged(t, s)
    s[-3:] = np.nan  # the last frames unmeasured: the last 10 µm of the run were not seen
    assert not recovery_converged(t, s)


def test_recovery_drift_is_the_fitted_change_whatever_the_frame_count():
    # a surface rising 0.03 µm per µm of travel: the fitted change over the last 10 µm is
    # 0.3 µm from 3 frames or 31 (a line is fitted exactly: round-off only), its error 0
    for step in (5.0, 1.0 / 3.0):
        t = np.arange(0.0, 40.0 + 1e-9, step)
        d, se = recovery_drift(t, -2.0 + 0.03 * t)
        assert d == pytest.approx(0.3, abs=1e-12) and se == pytest.approx(0.0, abs=1e-12)
    # one frame dipped by 0.5 µm at the middle of the last 10 µm (the FEM 0° 200-frame run,
    # docs/analysis.md): the range says 0.5 > 0.2, not converged; the fit is not tilted by a
    # frame at the mean travel (slope = δ·(t_k − t̄)/Σ(t − t̄)² = 0), and its error carries it:
    # residuals δ(1 − 1/n) once and −δ/n (n − 1) times, Σr² = δ²(n − 1)/n, n = 11
    t = np.arange(30.0, 40.0 + 1e-9, 1.0)
    s = np.full(t.size, -14.0)
    s[5] -= 0.5
    assert not recovery_converged(t, s)
    d, se = recovery_drift(t, s)
    sxx = float(((t - t.mean()) ** 2).sum())
    assert d == pytest.approx(0.0, abs=1e-12)
    assert se == pytest.approx(10.0 * math.sqrt(0.25 * 10 / 11 / 9 / sxx), rel=1e-12)
    # the flag's preconditions: NaN without the whole 10 µm or the last frame; no error from 2
    assert all(math.isnan(v) for v in recovery_drift([0.0, 4.0, 8.0], [0.0, 0.1, 0.2]))
    assert all(math.isnan(v) for v in recovery_drift(t, np.append(s[:-1], np.nan)))
    d, se = recovery_drift([0.0, 10.0], [0.0, 0.1])
    assert d == pytest.approx(0.1, abs=1e-12) and math.isnan(se)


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


def test_fem_surface_origin_from_the_start_positions():
    # FE nodes: the start height is the node's initial y less the plane's (offset 0); the mesh's
    # top nodes behind the tool started 1 µm above a plane at ys − 1
    from cfrpcut.analysis.surface import start_heights_um

    h, ys = 1.0, TOOL_Y + 2.5
    nodes, el = quad_mesh(80, 20, 0.0, ys - 20.0, h)
    start = start_heights_um({"position_m": nodes * 1e-6}, {"cutting_plane_y_um": ys - 1.0}, 0.0)
    m = measure_fem(nodes, el, np.ones(el.shape[0], bool), bottom_anchor(nodes, 0.1), element_size_um=h,
                    tool_x_um=TOOL_X, tool_y_um=TOOL_Y, top_um=TOP, clearance_deg=GAMMA,
                    expected_bouncing_back_um=R_EDGE, start_heights=start)
    assert m.valid and m.origin_um == pytest.approx(1.0, abs=1e-9)


def test_damage_depth():
    pos = block(0.0, 20.0, -10.0, -40.0)
    damaged = (pos[:, 1] > -22.0) & (pos[:, 0] < 5.0)  # damaged down to the row at -21.5
    bulk = np.ones(pos.shape[0], bool)
    # material of the deepest damaged particle reaches half a spacing below its centre: 22 − 10
    assert damage_depth_um(pos, damaged, bulk, -10.0, 0.5) == pytest.approx(12.0)
    assert damage_depth_um(pos, np.zeros_like(damaged), bulk, -10.0, 0.5) == 0.0
    # split at x = 5 (the damaged column lies at x < 5): all of it is before the cut's start
    assert damage_depths_um(pos, damaged, bulk, -10.0, 0.5, 5.0) == pytest.approx((0.0, 12.0, 0.0))
    assert damage_depths_um(pos, damaged, bulk, -10.0, 0.5, 0.0) == pytest.approx((12.0, 0.0, 0.0))
    # a far end at x = 4 (the column's centres at 0.5 … 4.5): the one at 4.5 is there, not in the cut
    assert damage_depths_um(pos, damaged, bulk, -10.0, 0.5, 0.0, 4.0) == pytest.approx((12.0, 0.0, 12.0))
    assert damage_depths_um(pos, damaged, bulk, -10.0, 0.5, 0.0, 0.0) == pytest.approx((0.0, 0.0, 12.0))


def test_measure_from_a_result_frame_matches_arrays():
    from cfrpcut.analysis.surface import measure_sph_frame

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


SCENE = {"tool_start_um": np.array([-25.0, TOOL_Y])}
ATTRS = {"resolution_um": S, "clearance_deg": GAMMA, "edge_radius_um": R_EDGE, "tool_contact_x_um": -5.0,
         "depth_um": DEPTH, "cutting_plane_y_um": TOOL_Y}


def test_run_monitor_flags_convergence_only_once_the_frames_are_stationary():
    """The run-time path: synthetic SPH frames (a surface relaxing as A e^{-x/λ}, loose debris
    above) through the monitor the solvers use; the flag after each frame is the closed form's."""
    from cfrpcut.analysis.monitor import SurfaceMonitor
    from cfrpcut.analysis.surface import damage_depths_sph_frame, measure_sph_frame

    mon = SurfaceMonitor(lambda fr: (measure_sph_frame(fr, SCENE, ATTRS), damage_depths_sph_frame(fr, ATTRS)), SCENE)
    travel = np.arange(60.0, 96.0, 1.0)  # the tool's x per frame; the tool stays put in the
    a, lam = 2.0, 5.0                   # scene frame of `workpiece`, its travel is the frame's x
    flags = []
    for k, x in enumerate(travel):
        h = TOOL_Y + 3.0 - a * np.exp(-(x - travel[0]) / lam)
        pos = np.vstack([workpiece(h), loose_debris(h)])
        # the tool at TOOL_X in the particles' frame: shift the particles instead of the tool
        shift = x - TOOL_X
        fr = {"step": 100 * k, "position_m": (pos + [shift, 0.0]) * 1e-6, "tool_x_m": x * 1e-6,
              "damage": np.zeros(pos.shape[0])}
        mon.observe(fr)
        assert mon.records[-1].surface.bouncing_back_um == pytest.approx(h - TOOL_Y, abs=0.05 * S)
        flags.append(mon.recovery_converged())
    x0 = travel[0]
    expected = [(x - x0 >= 10.0) and a * math.exp(-(x - 10.0 - x0) / lam) * (1.0 - math.exp(-10.0 / lam)) < 0.2
                for x in travel]
    assert flags == expected and not flags[20] and flags[21]
    assert mon.records[-1].damage_depth_um == 0.0 and mon.records[-1].damage_depth_entry_um == 0.0
    assert mon.note is None


def test_damage_depth_of_an_sph_frame_ignores_loose_and_intact_particles():
    from cfrpcut.analysis.surface import damage_depths_sph_frame

    pos = np.vstack([workpiece(TOOL_Y + 2.0), loose_debris(TOOL_Y + 2.0)])
    dmg = np.zeros(pos.shape[0])
    n_wp = workpiece(TOOL_Y + 2.0).shape[0]
    deep = np.argmin(np.abs(pos[:n_wp, 0] - 30.3) + np.abs(pos[:n_wp, 1] - (TOOL_Y - 7.5)))
    dmg[deep] = 1.0
    dmg[n_wp:] = 1.0  # the loose debris is damaged too, and lies above: it must not count
    fr = {"position_m": pos * 1e-6, "damage": dmg}
    # the deepest damaged particle's centre 7.5 below the cutting plane, its material 0.5 more
    assert damage_depths_sph_frame(fr, ATTRS)[0] == pytest.approx(8.0, abs=1e-9)
    dmg[deep] = 0.4  # below the damage threshold (0.5): intact
    assert damage_depths_sph_frame(fr, ATTRS)[0] == 0.0


def test_damage_at_the_entry_face_is_reported_apart_from_the_cut():
    """A damaged bulk particle deep below the cutting plane where the tool entered (x before
    the first contact + the depth of cut: the entry impact at the scaled speed, not the cut)
    sets the entry depth, not the damage depth; one just past that x is in the cut."""
    from cfrpcut.analysis.surface import cut_start_um, damage_depths_sph_frame

    pos = workpiece(TOOL_Y + 2.0)
    x_cut = cut_start_um(ATTRS)
    assert x_cut == pytest.approx(ATTRS["tool_contact_x_um"] + ATTRS["depth_um"])
    dmg = np.zeros(pos.shape[0])
    # one bulk particle 9.5 below the cutting plane, before the cut start; one 3.5 below, after it
    entry = np.argmin(np.abs(pos[:, 0] - (x_cut - 2.0)) + np.abs(pos[:, 1] - (TOOL_Y - 9.5)))
    cut = np.argmin(np.abs(pos[:, 0] - (x_cut + 2.0)) + np.abs(pos[:, 1] - (TOOL_Y - 3.5)))
    assert pos[entry, 0] < x_cut <= pos[cut, 0]
    dmg[[entry, cut]] = 1.0
    fr = {"position_m": pos * 1e-6, "damage": dmg}
    in_cut, at_entry, at_far_end = damage_depths_sph_frame(fr, ATTRS)
    assert at_far_end == 0.0  # ATTRS has no workpiece length: no far end
    # the particle's material reaches half a spacing below its centre
    assert in_cut == pytest.approx(TOOL_Y - (pos[cut, 1] - 0.5 * S), abs=1e-9)
    assert at_entry == pytest.approx(TOOL_Y - (pos[entry, 1] - 0.5 * S), abs=1e-9)
    assert at_entry > in_cut


def two_layer_fem():
    """An FE bulk block and an upper layer meshed on their own (duplicated interface nodes),
    joined by a row of cohesive elements; the upper layer's top is the machined surface."""
    h = 1.0
    y_if = TOOL_Y + 1.0  # the interface, 1 µm above the tool's lowest point
    lower, el_lo = quad_mesh(100, 10, 0.0, y_if - 10.0, h)
    upper, el_up = quad_mesh(100, 2, 0.0, y_if, h)  # its top at y_if + 2
    off = lower.shape[0]
    pos = np.vstack([lower, upper])
    quads = np.vstack([el_lo, el_up + off])
    top_lo = np.nonzero(np.isclose(lower[:, 1], y_if))[0]
    bot_up = off + np.nonzero(np.isclose(upper[:, 1], y_if))[0]
    coh = np.column_stack([top_lo[:-1], top_lo[1:], bot_up[1:], bot_up[:-1]])
    return pos, quads, coh, y_if


def test_fem_frame_connects_the_layers_through_the_cohesive_links_only():
    from cfrpcut.analysis.surface import damage_depths_fem_frame, measure_fem_frame

    pos, quads, coh, y_if = two_layer_fem()
    fr = {"position_m": pos * 1e-6, "elements": quads, "element_alive": np.ones(quads.shape[0], bool),
          "tool_x_m": TOOL_X * 1e-6, "damage": np.zeros(pos.shape[0])}
    # without the links the upper layer is a loose piece: the surface is the lower block's top
    m0 = measure_fem_frame(fr, SCENE, ATTRS)
    assert m0.bouncing_back_um == pytest.approx(y_if - TOOL_Y, abs=1e-12)
    # intact cohesive elements tie it to the bulk: the surface is its top, 2 µm higher
    m1 = measure_fem_frame(fr, SCENE, ATTRS, coh, np.ones(coh.shape[0], bool))
    assert m1.bouncing_back_um == pytest.approx(y_if + 2.0 - TOOL_Y, abs=1e-12)
    # failed cohesive elements: loose again
    m2 = measure_fem_frame(fr, SCENE, ATTRS, coh, np.zeros(coh.shape[0], bool))
    assert m2.bouncing_back_um == pytest.approx(m0.bouncing_back_um, abs=1e-12)
    # a tie triple (slave, master, master) links as well: one upper node tied to the block
    tie = np.array([[coh[40, 3], coh[40, 0], coh[40, 1], -1]])
    m3 = measure_fem_frame(fr, SCENE, ATTRS, tie, np.ones(1, bool))
    assert m3.bouncing_back_um == pytest.approx(m1.bouncing_back_um, abs=1e-12)
    # damage depth: a deleted element 3 rows below the interface, and a debonded interface node
    el_alive = np.ones(quads.shape[0], bool)
    row = np.isclose(pos[quads[:, 0], 1], y_if - 3.0) & np.isclose(pos[quads[:, 0], 0], 30.0)
    k = int(np.nonzero(row)[0][0])
    el_alive[k] = False
    fr_d = {**fr, "element_alive": el_alive}
    # deepest node of the deleted element: y_if − 3, i.e. 2 µm below the cutting plane (TOOL_Y)
    assert damage_depths_fem_frame(fr_d, ATTRS, coh, np.ones(coh.shape[0], bool))[0] == pytest.approx(2.0)
    # an element absent from the start (removed with the mesh, frame 0 has it dead) is no damage
    assert damage_depths_fem_frame(fr_d, ATTRS, coh, np.ones(coh.shape[0], bool), element_alive0=el_alive)[0] == 0.0
    dmg = np.zeros(pos.shape[0])
    dmg[coh[10, 0]] = 0.9  # a debonded interface node, above the cutting plane: depth 0
    assert damage_depths_fem_frame({**fr, "damage": dmg}, ATTRS, coh, np.ones(coh.shape[0], bool))[0] == 0.0


def test_fem_surface_walk_is_not_stopped_by_a_coarse_ehm_mesh_below():
    """A micro mesh (1 µm) tied on a coarse EHM mesh (2.5 µm): the column walk's gap limit is
    1.5 micro seeds, so from the EHM nodes it would stop inside the EHM; EHM nodes (phase 2 in
    the frames) link the bulk but are not surface candidates."""
    from cfrpcut.analysis.surface import measure_fem_frame

    y_ehm = TOOL_Y - 6.0
    ehm, el_e = quad_mesh(40, 4, 0.0, y_ehm - 10.0, 2.5)  # top at y_ehm
    mic, el_m = quad_mesh(100, 8, 0.0, y_ehm, 1.0)        # top at y_ehm + 8 = TOOL_Y + 2
    off = ehm.shape[0]
    pos = np.vstack([ehm, mic])
    quads = np.vstack([el_e, el_m + off])
    # tie: each micro bottom node to the two EHM top nodes of the edge it lies on
    top_e = np.nonzero(np.isclose(ehm[:, 1], y_ehm))[0]
    top_e = top_e[np.argsort(ehm[top_e, 0])]
    bot_m = off + np.nonzero(np.isclose(mic[:, 1], y_ehm))[0]
    j = np.minimum((pos[bot_m, 0] // 2.5).astype(int), top_e.size - 2)
    tie = np.column_stack([bot_m, top_e[j], top_e[j + 1], -np.ones(bot_m.size, int)])
    phase = np.r_[np.full(off, 2), np.zeros(mic.shape[0], int)].astype(np.int8)
    fr = {"position_m": pos * 1e-6, "elements": quads, "element_alive": np.ones(quads.shape[0], bool),
          "tool_x_m": TOOL_X * 1e-6}
    no_phase = measure_fem_frame(fr, SCENE, ATTRS, tie, np.ones(tie.shape[0], bool))
    # bins holding an EHM node column (gaps of 2.5) end their walk on the EHM: far too low
    assert no_phase.bouncing_back_um < 2.0 - 5.0
    m = measure_fem_frame({**fr, "phase": phase}, SCENE, ATTRS, tie, np.ones(tie.shape[0], bool))
    assert m.bouncing_back_um == pytest.approx(2.0, abs=1e-12)


def test_anchor_from_frame_0_ignores_a_fragment_fallen_below_the_workpiece():
    """A loose fragment can pass below the fixed bottom layer (FEM without self-contact);
    the lowest nodes of a later frame are then the fragment's. The monitors take the anchor
    from frame 0 (the fixed layer never moves)."""
    from cfrpcut.analysis.monitor import sph_monitor_for
    from cfrpcut.analysis.surface import frame_anchor, measure_sph_frame

    bb = 2.7
    wp = workpiece(TOOL_Y + bb)
    frag = block(50.0, 56.0, BOTTOM - 20.0, BOTTOM - 24.0)
    pos0 = np.vstack([wp, frag + [0.0, 60.0 - BOTTOM + 20.0 + 10.0]])  # frame 0: the fragment above
    pos1 = np.vstack([wp, frag])                                        # later: fallen below
    fr0 = {"position_m": pos0 * 1e-6, "tool_x_m": TOOL_X * 1e-6, "damage": np.zeros(pos0.shape[0])}
    fr1 = {**fr0, "position_m": pos1 * 1e-6}
    # per frame, the fragment would be the anchor and the workpiece "loose": 50 µm off
    wrong = measure_sph_frame(fr1, SCENE, ATTRS)
    assert wrong.bouncing_back_um < bb - 40.0
    a0 = frame_anchor(fr0, ATTRS)
    assert measure_sph_frame(fr1, SCENE, ATTRS, anchor=a0).bouncing_back_um == pytest.approx(bb, abs=0.05 * S)
    mon = sph_monitor_for(SCENE, ATTRS)
    mon.observe(fr0)
    mon.observe(fr1)
    assert mon.records[-1].surface.bouncing_back_um == pytest.approx(bb, abs=0.05 * S)


def test_damage_next_to_the_fixed_far_end_is_reported_apart_from_the_cut():
    """A damaged particle in the fixed far-end layer or within FAR_END_REACH spacings of it
    (a boundary artefact: docs/analysis.md "Damage depth") sets the far-end depth, not the
    damage depth; one just before that band is in the cut. The band: the workpiece length less
    FAR_END_REACH resolutions and less the fixed layer inside the workpiece that SPH results
    written before 2026-12-25 record (`fixed_far_end_um`; since then it is outside)."""
    from cfrpcut.analysis.surface import FAR_END_REACH, damage_depths_sph_frame, far_end_x_um

    pos = workpiece(TOOL_Y + 2.0)  # material to x = 120
    attrs = {**ATTRS, "workpiece_length_um": 120.0, "fixed_far_end_um": 3.0 * S}
    x_far = far_end_x_um(attrs)
    assert x_far == pytest.approx(120.0 - 3.0 * S - FAR_END_REACH * S)
    assert far_end_x_um({**attrs, "fixed_far_end_um": 0.0}) == pytest.approx(120.0 - FAR_END_REACH * S)
    dmg = np.zeros(pos.shape[0])
    far = np.argmin(np.abs(pos[:, 0] - 119.5) + np.abs(pos[:, 1] - (TOOL_Y - 15.5)))  # in the fixed layer
    near = np.argmin(np.abs(pos[:, 0] - (x_far - 0.5)) + np.abs(pos[:, 1] - (TOOL_Y - 4.5)))
    assert pos[near, 0] < x_far <= pos[far, 0]
    dmg[[far, near]] = 1.0
    in_cut, at_entry, at_far_end = damage_depths_sph_frame({"position_m": pos * 1e-6, "damage": dmg}, attrs)
    assert in_cut == pytest.approx(TOOL_Y - (pos[near, 1] - 0.5 * S), abs=1e-9)
    assert at_far_end == pytest.approx(TOOL_Y - (pos[far, 1] - 0.5 * S), abs=1e-9)
    assert at_entry == 0.0


def test_sph_fixed_layers_lie_outside_the_workpiece_the_free_particles_tile():
    """The free SPH particles tile the workpiece box (the lattice of `lattice_in_box`), as the
    FEM mesh does, whose face nodes it fixes; the `fixed_layers` fixed layers continue the
    lattice beyond the far end and below the bottom (corner included), each with the phase of
    the nearest free lattice point. So neither method records a fixed layer inside the
    workpiece (`fixed_far_end_um`, which SPH results before 2026-12-25 carry)."""
    from cfrpcut.config import validate_case
    from cfrpcut.scene.zones import build_scene
    from cfrpcut.sph.particles import lattice_in_box, scene_particles

    base = {"version": 1, "dimension": 2, "cut": {"length_um": 20.0},
            "workpiece": {"fibre_orientation_deg": 90.0}}
    sph = build_scene(validate_case({**base, "method": {"kind": "sph", "spacing_um": 1.5, "fixed_layers": 4}}))
    fem = build_scene(validate_case({**base, "method": {"kind": "fem"}}))
    assert "fixed_far_end_um" not in sph.summary() and "fixed_far_end_um" not in fem.summary()
    wp, s = sph.workpiece, 1.5
    p = scene_particles(sph, spacing_um=s, fixed_layers=4, densities={"matrix": 1.0, "fibre": 2.0, "ehm": 3.0})
    x_um = p.x * 1e6
    fixed = p.fixed[:, 0]
    assert np.array_equal(p.fixed[:, 0], p.fixed[:, 1])
    free = x_um[~fixed]
    want = lattice_in_box(wp.x0, wp.x1, wp.y0, wp.y1, s)
    np.testing.assert_allclose(np.sort(free, axis=0), np.sort(want, axis=0), atol=1e-9)
    x_last, y_first = want[:, 0].max(), want[:, 1].min()
    out = (x_um[:, 0] > x_last + 1e-9) | (x_um[:, 1] < y_first - 1e-9)
    assert np.array_equal(fixed, out)
    # four layers beyond x1 and below y0, on the same lattice: the extreme fixed centres
    assert x_um[:, 0].max() == pytest.approx(x_last + 4 * s) and x_um[:, 1].min() == pytest.approx(y_first - 4 * s)
    assert fixed.sum() == (4 * len(np.unique(want[:, 1])) + 4 * len(np.unique(want[:, 0])) + 16)
    # a fixed particle's phase is that of the free point nearest to it (fibre layers run down
    # through the bottom layers at 90°, so both phases occur there)
    near = np.column_stack([np.minimum(x_um[:, 0], x_last), np.maximum(x_um[:, 1], y_first)])
    key = {tuple(np.round(q, 6)): ph for q, ph in zip(free, p.phase[~fixed])}
    assert all(key[tuple(np.round(q, 6))] == ph for q, ph in zip(near[fixed], p.phase[fixed]))
