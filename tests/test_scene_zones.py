"""Scene assembly (scene/zones.py): boxes, tool start/end, zones, checks, arrays for HDF5."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from cfrpcut.scene import rules
from cfrpcut.scene.zones import EHM, MICRO, OUTSIDE, Scene, build_scene, tool_front_um


def make_case(dimension=2, theta=0.0, method="sph", **over):
    """A stand-in with the field paths of the validated case model (cfrpcut/config)."""
    D, vf, depth = 7.5, 0.6, 15.0
    P = rules.period_normal_um(dimension, D, vf)
    tool = SimpleNamespace(edge_radius_um=5.0, rake_deg=25.0, clearance_deg=10.0,
                           rake_face_length_um=60.0, flank_face_length_um=60.0)
    cut = SimpleNamespace(depth_um=depth, speed_mm_per_min=500.0,
                          length_um=rules.default_cut_length_um(theta, depth, 5.0, 10.0, P),
                          start_gap_um=2.0, ramp_um=3.0)
    wp = SimpleNamespace(fibre_orientation_deg=theta, fibre_diameter_um=D, fibre_volume_fraction=vf,
                         layer_offset_um=0.0, micro_zone_depth_um=rules.micro_zone_depth_um(theta, depth),
                         ahead_um=30.0, ehm_depth_um=30.0, ehm_element_size_um=10.0)
    m = SimpleNamespace(kind=method, spacing_um=1.0 if dimension == 2 else 0.5, seed_um=1.0 if dimension == 2 else 0.5,
                        fixed_layers=3)
    case = SimpleNamespace(dimension=dimension, tool=tool, cut=cut, workpiece=wp, method=m)
    for path, value in over.items():
        block, name = path.split("__")
        setattr(getattr(case, block), name, value)
    return case


def tool_phi(scene, pts, pos):
    return scene.tool.signed_distance(np.asarray(pts, dtype=np.float64), pos)[0]


@pytest.mark.parametrize("rake", [25.0, 0.0, -10.0])
@pytest.mark.parametrize("gap", [2.0, 0.5])
def test_tool_starts_exactly_start_gap_clear_of_the_workpiece(rake, gap):
    sc = build_scene(make_case(tool__rake_deg=rake, cut__start_gap_um=gap))
    wp = sc.workpiece
    # distance from the tool at its start to the workpiece = min φ over the workpiece's
    # entry face x = 0 and its top surface y = 0 (the tool is left of / above them)
    y = np.linspace(wp.y0, wp.y1, 20001)
    x = np.linspace(0.0, 20.0, 20001)
    faces = np.vstack([np.column_stack([np.zeros_like(y), y]), np.column_stack([x, np.zeros_like(x)])])
    d = tool_phi(sc, faces, sc.tool_start_um)
    # 1e-6 µm: the bisection for the start position stops at 1e-9 µm; the samples are
    # 1e-3 µm apart, and the distance is flat (to second order) at its minimum
    assert d.min() >= gap - 1e-9
    assert d.min() == pytest.approx(gap, abs=1e-6)
    # and no point of the workpiece is inside the tool (a grid over its first 20 µm)
    X, Y = np.meshgrid(np.linspace(0, 20, 81), np.linspace(wp.y0, wp.y1, 301))
    assert tool_phi(sc, np.column_stack([X.ravel(), Y.ravel()]), sc.tool_start_um).min() >= gap - 1e-9


def test_lowest_point_runs_on_the_cutting_plane_and_the_margins_hold():
    case = make_case(theta=45.0)
    sc = build_scene(case)
    assert sc.tool_start_um[1] == -15.0 and sc.tool_end_um[1] == -15.0
    assert sc.cutting_plane_y_um == -15.0
    # the cut length is the travel from first contact, when the fillet's foremost point (r ahead
    # of the lowest point for a positive rake) touches the workpiece end x = 0
    assert sc.tool_contact_x_um == pytest.approx(-5.0, abs=1e-6)
    assert sc.tool_end_um[0] == pytest.approx(case.cut.length_um - 5.0, abs=1e-6)
    assert sc.tool_travel_um == pytest.approx(case.cut.length_um + 2.0, abs=1e-6)  # + the start gap
    # at first contact the tool touches the workpiece: min φ over its entry face is 0
    y = np.linspace(sc.workpiece.y0, 0.0, 20001)
    face = np.column_stack([np.zeros_like(y), y])
    assert tool_phi(sc, face, (sc.tool_contact_x_um, -15.0)).min() == pytest.approx(0.0, abs=1e-6)
    # the workpiece extends `ahead` beyond the tool's front at its final position
    y = np.linspace(sc.workpiece.y0, 0.0, 20001)
    end_face = np.column_stack([np.full_like(y, sc.workpiece.x1), y])
    assert tool_phi(sc, end_face, sc.tool_end_um).min() == pytest.approx(30.0, abs=1e-6)
    # depth: micro zone d(θ) below the cutting plane, then the EHM layer
    assert sc.micro_zone.y0 == pytest.approx(-15.0 - 30.0)  # max(2·15, d(45°) = 24)
    assert sc.ehm_zone.y0 == pytest.approx(-45.0 - 30.0) and sc.ehm_zone.y1 == sc.micro_zone.y0
    assert sc.workpiece.y0 == sc.ehm_zone.y0 and sc.workpiece.y1 == 0.0


def test_tool_front_reach_in_closed_form():
    from cfrpcut.scene.tool import ToolProfile

    # rake ≥ 0: the fillet's foremost point (r ahead of the lowest point, at height r)
    assert tool_front_um(ToolProfile(5.0, 25.0, 10.0, 60, 60), 15.0) == pytest.approx(5.0, abs=1e-5)
    # negative rake α: the rake face leans forward; at height h the face is at
    # r cos α + (h − r(1 + sin α)) tan|α| ahead (α = −10°, r = 5, h = 15)
    a = math.radians(-10.0)
    expect = 5.0 * math.cos(a) + (15.0 - 5.0 * (1 + math.sin(a))) * math.tan(-a)
    assert tool_front_um(ToolProfile(5.0, -10.0, 15.0, 60, 60), 15.0) == pytest.approx(expect, abs=1e-5)


def test_zone_query():
    sc = build_scene(make_case(theta=90.0))
    y_mb = sc.micro_zone.y0
    pts = np.array([
        [10.0, -1.0], [10.0, y_mb + 1e-9], [10.0, y_mb], [10.0, y_mb - 1e-9], [10.0, sc.workpiece.y0 + 0.1],
        [-0.1, -5.0], [10.0, 0.1], [sc.workpiece.x1 + 0.1, -5.0], [10.0, sc.workpiece.y0 - 0.1],
    ])
    np.testing.assert_array_equal(sc.zone_at(pts), [MICRO, MICRO, MICRO, EHM, EHM, OUTSIDE, OUTSIDE, OUTSIDE, OUTSIDE])
    assert sc.zone_at(pts).dtype == np.int8


def test_tool_never_reaches_the_ehm_along_its_path():
    sc = build_scene(make_case(theta=0.0))
    # sample the tool surface along its path: every point of it inside the workpiece is micro
    outline = sc.tool.outline(n_arc=200)
    for t in np.linspace(0.0, sc.tool_travel_um, 50):
        pos = np.array(sc.tool_position_at(t))
        z = sc.zone_at(outline + pos)
        assert not np.any(z == EHM)


def test_micro_zone_too_shallow_is_refused_naming_the_fields():
    with pytest.raises(ValueError) as e:
        build_scene(make_case(workpiece__micro_zone_depth_um=1.5))
    msg = str(e.value)
    assert "workpiece.micro_zone_depth_um = 1.5" in msg and "cut.depth_um = 15" in msg
    assert "method.spacing_um" in msg and "\n" not in msg
    with pytest.raises(ValueError, match="method.seed_um"):
        build_scene(make_case(method="fem", workpiece__micro_zone_depth_um=0.0))


def test_impossible_inputs_name_their_fields():
    with pytest.raises(ValueError, match="cut.depth_um = 0: the tool cannot reach"):
        build_scene(make_case(cut__depth_um=0.0))
    with pytest.raises(ValueError, match="tool.rake_face_length_um"):
        build_scene(make_case(tool__rake_face_length_um=5.0))
    with pytest.raises(ValueError, match="minimum fibre gap"):
        build_scene(make_case(dimension=3, method__spacing_um=1.0))
    with pytest.raises(ValueError, match="matrix layer"):
        build_scene(make_case(method__spacing_um=3.0))


@pytest.mark.parametrize("dimension", [2, 3])
def test_arrays_and_summary(dimension):
    sc = build_scene(make_case(dimension=dimension, theta=135.0))
    arr = sc.to_arrays()
    for k in ("workpiece_box_um", "micro_zone_box_um", "ehm_zone_box_um", "tool_outline_um", "tool_start_um",
              "tool_end_um", "fibre_axis", "phase_map", "phase_map_x_um", "phase_map_y_um", "tool_geom_um"):
        assert k in arr, k
    ph = arr["phase_map"]
    assert ph.dtype == np.int8 and ph.shape == (arr["phase_map_y_um"].size, arr["phase_map_x_um"].size)
    # the map is the layout sampled at its own coordinates
    X, Y = np.meshgrid(arr["phase_map_x_um"], arr["phase_map_y_um"])
    np.testing.assert_array_equal(ph, sc.phase_at(np.column_stack([X.ravel(), Y.ravel()])).reshape(ph.shape))
    assert ("interfaces_um" in arr) == (dimension == 2)
    s = sc.summary()
    assert 0.0 < s["micro_fibre_fraction"] < 1.0  # reported, not a rule (issue 2)
    assert s["dimension"] == dimension and s["fibre_orientation_deg"] == 135.0
    assert s["strip_width_um"] == pytest.approx(0.5 * rules.square_cell_3d_um(7.5, 0.6) if dimension == 3 else 0.0)


def test_3d_zone_query_respects_the_strip():
    sc = build_scene(make_case(dimension=3, theta=90.0))
    w = sc.strip_z_um[1]
    pts = np.array([[10.0, -5.0, 0.0], [10.0, -5.0, w], [10.0, -5.0, w + 0.01], [10.0, -5.0, -0.01]])
    np.testing.assert_array_equal(sc.zone_at(pts), [MICRO, MICRO, OUTSIDE, OUTSIDE])


def test_plain_numbers_constructor_matches_from_case():
    case = make_case(theta=45.0)
    a = build_scene(case)
    b = Scene.build(
        dimension=2, theta_deg=45.0, fibre_diameter_um=7.5, volume_fraction=0.6, layer_offset_um=0.0,
        depth_um=15.0, cut_length_um=case.cut.length_um, start_gap_um=2.0, micro_zone_depth_um=30.0,
        ahead_um=30.0, ehm_depth_um=30.0, edge_radius_um=5.0, rake_deg=25.0, clearance_deg=10.0,
        rake_face_length_um=60.0, flank_face_length_um=60.0, resolution_um=1.0, ramp_um=3.0,
    )
    assert a.summary() == b.summary()


@pytest.mark.parametrize("method, theta", [("sph", 0.0), ("fem", 135.0)])
def test_from_a_validated_case(method, theta):
    from cfrpcut.config.case import default_case

    case = default_case(method, theta)
    sc = build_scene(case)
    assert sc.method == method and sc.resolution_um == 1.0
    assert sc.layout.theta_deg == theta and sc.depth_um == case.cut.depth_um
    assert sc.micro_zone_depth_um == case.workpiece.micro_zone_depth_um
    assert sc.tool_end_um[0] - sc.tool_contact_x_um == pytest.approx(case.cut.length_um, abs=1e-6)
