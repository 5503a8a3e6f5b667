"""Fibre-conforming micro-zone meshes for θ = 0, 5, …, 175 and the cohesive split."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfrpcut.fem import cohesive_mesh, mesh as fm, quality
from cfrpcut.materials import data

SEED = 1.0
LENGTH, DEPTH = 80.0, 24.0          # µm: several layers and top/bottom crossings at every θ
OFFSET = 0.3                        # µm: a generic layer offset (not aligned with anything)
CUT = -10.4                         # µm: a cutting plane on no interface and no seed multiple
REPORTED = {}


@pytest.fixture(scope="module")
def meshes():
    return {th: fm.micro_zone_mesh(th, LENGTH, DEPTH, SEED, OFFSET, cut_plane_y_um=CUT) for th in range(0, 180, 5)}


@pytest.mark.parametrize("theta", list(range(0, 180, 5)))
def test_mesh_conforms_flat_top_and_quality(meshes, theta):
    m = meshes[theta]
    r = quality.quality_report(m)
    REPORTED[theta] = r
    # conformity: no element straddles an interface (25 interior samples each against the
    # phase of the geometry), every phase-change edge lies on an interface and together they
    # cover the interfaces' whole length (1e-9: summation roundoff of ~100 edge lengths)
    assert r["straddling"] == 0
    assert r["off_interface"] == 0
    assert abs(r["covered_fraction"] - 1.0) < 1e-9
    assert m.info["interfaces"], "the zone must contain interfaces for this test to mean anything"
    assert r["flat_top"]
    assert r["inverted"] == 0
    strict = theta in (0, 45, 90, 135)
    assert r["min_angle_deg"] >= (40.0 if strict else 20.0) - 1e-9
    assert r["max_aspect"] <= (2.0 if strict else 5.0) + 1e-9
    # the zone covers the box asked for (the mesher may only widen it)
    x0, x1, yb, yt = m.info["box_um"]
    assert yt == 0.0 and yb <= -DEPTH + 1e-12
    assert m.nodes_um[m.node_set("top"), 0].min() <= 1e-9
    assert m.nodes_um[m.node_set("top"), 0].max() >= LENGTH - 1e-9
    dt = r["stable_dt_s"]
    c = math.sqrt(quality.fibre_axial_modulus_Pa() / data.FIBRE_DENSITY_KG_PER_M3)
    assert dt == pytest.approx(r["min_char_length_um"] * 1e-6 / c, rel=1e-12)
    print(f"theta={theta:3d} {r['mesher']:18s} elements={r['n_elements']:5d} "
          f"min_angle={r['min_angle_deg']:5.1f} max_aspect={r['max_aspect']:4.2f} "
          f"dt_stable={dt:.3e} s kinked_area={r['kinked_area_um2']:.1f} um2")


def test_phase_matches_the_layer_pattern_away_from_kinks():
    for th in (0, 10, 45, 135, 170):
        m = fm.micro_zone_mesh(th, LENGTH, DEPTH, SEED, OFFSET)
        cen = m.centroids_um()
        far = (cen[:, 1] < -2.5 * SEED) & (cen[:, 1] > m.info["y_bottom_um"] + 2.5 * SEED)
        straight = fm.layer_phase(cen[far, 0], cen[far, 1], th, OFFSET, 7.5, 12.5)
        assert np.array_equal(m.phase[far], straight)
    # θ = 90°, a zone four periods wide from an interface: fibre area fraction = D/P exactly
    m = fm.micro_zone_mesh(90.0, 50.0, 10.0, SEED, 0.0)
    a = quality.signed_areas(m.nodes_um, m.quads)
    x0, x1 = m.nodes_um[:, 0].min(), m.nodes_um[:, 0].max()
    assert (x0, x1) == (pytest.approx(0.0, abs=1e-12), pytest.approx(50.0))
    assert a[m.phase == fm.FIBRE].sum() / a.sum() == pytest.approx(7.5 / 12.5, rel=1e-12)


def test_fibre_wave_speed_constant():
    # √(C11/ρ) with C11 the (1,1) entry of the inverse compliance of Table 1 (≈ 236.5 GPa,
    # 11.53 km/s). For a transversely isotropic solid (axis 1, E2 = E3, ν13 = ν12, ν32 = ν23)
    # the inverse in closed form is C11 = E1 (1 − ν23) / (1 − ν23 − 2 ν12 ν21), ν21 = ν12 E2/E1;
    # the fibre is orthotropic only through G23, which C11 does not involve: equal to round-off
    f = data.FIBRE
    E1, E2, n12, n23 = f["E1_GPa"] * 1e9, f["E2_GPa"] * 1e9, f["nu12"], f["nu23"]
    n21 = n12 * E2 / E1
    c11 = E1 * (1 - n23) / (1 - n23 - 2 * n12 * n21)
    assert quality.fibre_axial_modulus_Pa() == pytest.approx(c11, rel=1e-12)
    assert quality.fibre_axial_wave_speed() == pytest.approx(
        math.sqrt(c11 / data.FIBRE_DENSITY_KG_PER_M3), rel=1e-12)


@pytest.mark.parametrize("theta", [0, 15, 90, 165])
def test_mesher_is_deterministic(theta):
    a = fm.micro_zone_mesh(theta, 40.0, 16.0, SEED, 1.1)
    b = fm.micro_zone_mesh(theta, 40.0, 16.0, SEED, 1.1)
    assert np.array_equal(a.nodes_um, b.nodes_um)
    assert np.array_equal(a.quads, b.quads)
    assert np.array_equal(a.phase, b.phase)


def test_theta0_sliver_at_top_is_snapped_and_reported():
    # an interface 0.2 µm under the top: snapped onto it, its area reported
    m = fm.micro_zone_mesh(0.0, 20.0, 16.0, SEED, -0.2)
    assert m.info["snapped_area_um2"] == pytest.approx(0.2 * 20.0)
    r = quality.quality_report(m)
    assert r["straddling"] == 0 and r["max_aspect"] <= 2.0 + 1e-12


def _components(quads, n_nodes):
    parent = np.arange(n_nodes)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    for q in quads:
        r0 = find(q[0])
        for k in q[1:]:
            rk = find(k)
            if rk != r0:
                parent[rk] = r0
    used = np.unique(quads)
    return len({find(i) for i in used})


@pytest.mark.parametrize("theta", [0, 10, 45, 135])
def test_cohesive_split_on_every_interface(theta):
    m = fm.micro_zone_mesh(theta, 50.0, 20.0, SEED, OFFSET)
    cm = cohesive_mesh.split_interfaces(m)
    conf = quality.conformity(m)
    # one cohesive element per interface edge: together they have the interfaces' length
    assert cm.cohesive_length_um.sum() == pytest.approx(conf["interface_length"], rel=1e-9)
    # twins sit on their originals
    assert np.array_equal(cm.nodes_um, m.nodes_um[cm.node_parent])
    pa = cm.nodes_um[cm.cohesive_nodes]
    assert np.allclose(pa[:, 0], pa[:, 2], atol=0) and np.allclose(pa[:, 1], pa[:, 3], atol=0)
    # the bulk elements are the matrix and the fibre element, and the edge belongs to both
    assert np.all(m.phase[cm.cohesive_bulk[:, 0]] == fm.MATRIX)
    assert np.all(m.phase[cm.cohesive_bulk[:, 1]] == fm.FIBRE)
    for c in range(cm.n_cohesive):
        am, bm, af, bf = cm.cohesive_nodes[c]
        assert am in cm.quads[cm.cohesive_bulk[c, 0]] and bm in cm.quads[cm.cohesive_bulk[c, 0]]
        assert af in cm.quads[cm.cohesive_bulk[c, 1]] and bf in cm.quads[cm.cohesive_bulk[c, 1]]
    # the normal points from the matrix into the fibre
    mid = 0.5 * (pa[:, 0] + pa[:, 1])
    eps = 0.05 * SEED
    assert np.all(m.phase_at(mid + eps * cm.cohesive_normal) == fm.FIBRE)
    assert np.all(m.phase_at(mid - eps * cm.cohesive_normal) == fm.MATRIX)
    assert np.allclose(np.linalg.norm(cm.cohesive_normal, axis=1), 1.0)
    # after the split no fibre element shares a node with a matrix element: the mesh falls
    # apart into one piece per layer (a layer = a connected same-phase region)
    fib, mat = cm.phase == fm.FIBRE, cm.phase == fm.MATRIX
    assert not set(np.unique(cm.quads[fib])) & set(np.unique(cm.quads[mat]))
    pieces = _components(cm.quads, len(cm.nodes_um))
    layers = _components(m.quads[fib], m.n_nodes) + _components(m.quads[mat], m.n_nodes)
    assert pieces == layers


def test_fail_by_connectivity():
    m = fm.micro_zone_mesh(90.0, 30.0, 8.0, SEED, OFFSET)
    cm = cohesive_mesh.split_interfaces(m)
    alive_bulk = np.ones(m.n_elements)
    dead = cm.cohesive_bulk[3, 1]
    alive_bulk[dead] = 0.0
    alive_c = np.ones(cm.n_cohesive)
    cohesive_mesh.fail_by_connectivity(alive_bulk, cm.cohesive_bulk, alive_c)
    expect = np.where(np.any(cm.cohesive_bulk == dead, axis=1), 0.0, 1.0)
    assert np.array_equal(alive_c, expect) and alive_c.sum() < cm.n_cohesive


def _passes(m, strict):
    r = quality.quality_report(m)
    return (r["straddling"] == 0 and r["off_interface"] == 0 and abs(r["covered_fraction"] - 1) < 1e-9
            and r["flat_top"] and r["inverted"] == 0
            and r["min_angle_deg"] >= (40.0 if strict else 20.0) - 1e-9
            and r["max_aspect"] <= (2.0 if strict else 5.0) + 1e-9), r


@pytest.mark.parametrize("theta", [0, 30, 45, 90, 135, 150])
def test_structured_meshes_pass_for_every_layer_offset(theta):
    # the offset moves interfaces onto the top, the bottom and the zone's ends: no sliver
    for off in np.linspace(0.0, 12.5, 26):
        ok, r = _passes(fm.micro_zone_mesh(theta, 40.0, 24.0, SEED, off, cut_plane_y_um=CUT),
                        theta in (0, 45, 90, 135))
        assert ok, (off, r)


@pytest.mark.parametrize("theta", [0, 30, 45, 90, 135, 150])
@pytest.mark.parametrize("seed", [1.0, 2.0, 1.5])
def test_the_cutting_plane_is_a_node_row_of_the_structured_meshes(theta, seed):
    """For every layer offset (and seeds whose rows from the top miss the plane: 24 µm and
    10.4 µm are multiples of none of them): a row of nodes lies on the plane, so the tool's
    lowest point travels along element edges. At θ = 0 the exception is an interface within
    half a seed of the plane (a sliver row otherwise): the nearest row is then that
    interface's, less than half a seed away."""
    for off in np.linspace(0.0, 12.5, 51):
        m = fm.micro_zone_mesh(theta, 40.0, 24.0, seed, off, cut_plane_y_um=CUT)
        d = float(np.min(np.abs(m.nodes_um[:, 1] - CUT)))
        assert m.info["cut_plane_row_distance_um"] == pytest.approx(d, abs=1e-12)
        near = [v for v in fm.interface_values(-24.0 - 12.5, 0.0, off, 7.5, 12.5) if abs(v - CUT) < 0.5 * seed]
        if theta == 0 and near:
            assert d == pytest.approx(min(abs(v - CUT) for v in near), abs=1e-12) and d < 0.5 * seed
        else:
            assert d < 1e-12, (off, d)
    # without a plane the rows are one seed apart from the top (the meshes before the plane)
    assert fm.micro_zone_mesh(theta, 40.0, 24.0, seed, 0.3).info["cut_plane_row_distance_um"] is None


@pytest.mark.parametrize("theta,off", [(5, 6.0), (20, 11.9), (170, 3.3)])
def test_unstructured_meshes_pass_for_other_offsets(theta, off):
    ok, r = _passes(fm.micro_zone_mesh(theta, 60.0, 24.0, SEED, off), False)
    assert ok, r


def test_cohesive_split_of_a_tied_two_zone_mesh_keeps_the_tie():
    micro = fm.micro_zone_mesh(45.0, 40.0, 12.0, SEED, OFFSET)
    tz = fm.two_zone_mesh(micro, 20.0)
    cm = cohesive_mesh.split_two_zone(tz)
    # no slave is split: no twin sits at the micro bottom, so every bottom node stays tied
    twins = cm.node_parent[tz.mesh.n_nodes:]
    assert not np.isin(twins, tz.tie.slaves).any()
    bottom_y = micro.info["y_bottom_um"]
    micro_nodes = np.unique(cm.quads[:tz.n_micro_elements])
    on_bottom = micro_nodes[np.abs(cm.nodes_um[micro_nodes, 1] - bottom_y) < 1e-9]
    assert np.array_equal(np.sort(on_bottom), np.sort(tz.tie.slaves))
    # the cohesive elements still cover the whole interface length
    assert cm.cohesive_length_um.sum() == pytest.approx(quality.conformity(micro)["interface_length"], rel=1e-9)
