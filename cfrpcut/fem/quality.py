"""Mesh quality and conformity checks, and the stable time step of a quad mesh.

Plain numpy (set-up time, not the hot loop). Lengths in the mesh's units (µm for
``QuadMesh``), angles in degrees, the time step in seconds.
"""

from __future__ import annotations

import math

import numpy as np

from cfrpcut.fem import quad
from cfrpcut.materials import data


def element_angles_deg(nodes, quads) -> np.ndarray:
    """Interior corner angles (m, 4), degrees; a corner of an inverted element reads > 180."""
    p = nodes[quads]
    prev = np.roll(p, 1, axis=1) - p
    nxt = np.roll(p, -1, axis=1) - p
    cross = nxt[..., 0] * prev[..., 1] - nxt[..., 1] * prev[..., 0]
    dot = np.sum(nxt * prev, axis=-1)
    ang = np.degrees(np.arctan2(cross, dot))
    return np.where(ang < 0, ang + 360.0, ang)


def edge_lengths(nodes, quads) -> np.ndarray:
    p = nodes[quads]
    return np.linalg.norm(np.roll(p, -1, axis=1) - p, axis=-1)


def aspect_ratio(nodes, quads) -> np.ndarray:
    """Longest over shortest edge, per element."""
    e = edge_lengths(nodes, quads)
    return e.max(axis=1) / e.min(axis=1)


def signed_areas(nodes, quads) -> np.ndarray:
    p = nodes[quads]
    return 0.5 * ((p[:, 2, 0] - p[:, 0, 0]) * (p[:, 3, 1] - p[:, 1, 1])
                  - (p[:, 3, 0] - p[:, 1, 0]) * (p[:, 2, 1] - p[:, 0, 1]))


def fibre_axial_modulus_Pa() -> float:
    """C11 of the fibre (Table 1): the (1,1) entry of the inverse orthotropic compliance (≈ 236.5 GPa)."""
    f = data.FIBRE
    E1, E2, n12, n23 = f["E1_GPa"], f["E2_GPa"], f["nu12"], f["nu23"]
    S = np.zeros((6, 6))
    S[0, 0], S[1, 1], S[2, 2] = 1 / E1, 1 / E2, 1 / E2
    S[0, 1] = S[1, 0] = S[0, 2] = S[2, 0] = -n12 / E1
    S[1, 2] = S[2, 1] = -n23 / E2
    S[3, 3], S[4, 4], S[5, 5] = 1 / f["G23_GPa"], 1 / f["G12_GPa"], 1 / f["G12_GPa"]
    return float(np.linalg.inv(S)[0, 0]) * 1e9


def fibre_axial_wave_speed() -> float:
    """c = √(C11/ρ) of the fibre along its axis, m/s (≈ 11.5 km/s)."""
    return math.sqrt(fibre_axial_modulus_Pa() / data.FIBRE_DENSITY_KG_PER_M3)


def characteristic_lengths(nodes, quads) -> np.ndarray:
    """L = A/ℓ_max per element (same units as nodes); see quad.characteristic_length."""
    out = np.empty(quads.shape[0])
    quad.characteristic_length(np.ascontiguousarray(nodes, dtype=float),
                               np.ascontiguousarray(quads, dtype=np.int64), out)
    return out


def stable_time_step(mesh, wave_speed_m_per_s=None) -> float:
    """min over elements of L / c, seconds (no safety factor), c = the fibre's axial speed by default."""
    c = fibre_axial_wave_speed() if wave_speed_m_per_s is None else float(wave_speed_m_per_s)
    return float(characteristic_lengths(mesh.nodes_m, mesh.quads).min() / c)


def _edges(quads):
    e = np.stack([quads, np.roll(quads, -1, axis=1)], axis=-1).reshape(-1, 2)
    return np.sort(e, axis=1)


def edge_adjacency(quads):
    """(edges (k, 2) sorted node pairs, elems (k, 2) with −1 for a boundary edge, local (k, 2))."""
    e = _edges(quads)
    m = quads.shape[0]
    elem = np.repeat(np.arange(m), 4)
    loc = np.tile(np.arange(4), m)
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, elem, loc = e[order], elem[order], loc[order]
    same = np.all(e[1:] == e[:-1], axis=1)
    starts = np.flatnonzero(np.concatenate([[True], ~same]))
    counts = np.diff(np.concatenate([starts, [len(e)]]))
    if np.any(counts > 2):
        raise ValueError("an edge is shared by more than two quads: the mesh is not a manifold")
    edges = e[starts]
    elems = -np.ones((len(starts), 2), dtype=np.int64)
    locs = -np.ones((len(starts), 2), dtype=np.int64)
    elems[:, 0], locs[:, 0] = elem[starts], loc[starts]
    two = counts == 2
    elems[two, 1], locs[two, 1] = elem[starts[two] + 1], loc[starts[two] + 1]
    return edges, elems, locs


def _point_segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def conformity(mesh, samples: int = 5) -> dict:
    """Does every element lie in one phase, and do element edges cover every interface?

    * straddling: elements where the phase at any of samples² interior points (bilinear map,
      ξ, η ∈ (−0.9, 0.9)) differs from the element's phase;
    * off_interface: phase-change edges whose end points or midpoint are not on an interface;
    * covered_fraction: total length of phase-change edges over the interfaces' length.
    """
    nodes, quads = mesh.nodes_um, mesh.quads
    g = np.linspace(-0.9, 0.9, samples)
    xi, eta = np.meshgrid(g, g)
    xi, eta = xi.ravel(), eta.ravel()
    N = 0.25 * np.stack([(1 - xi) * (1 - eta), (1 + xi) * (1 - eta), (1 + xi) * (1 + eta), (1 - xi) * (1 + eta)], 1)
    pts = np.einsum("sa,mad->msd", N, nodes[quads])
    ph = mesh.phase_at(pts.reshape(-1, 2)).reshape(len(quads), -1)
    straddling = np.flatnonzero(np.any(ph != mesh.phase[:, None], axis=1))
    edges, elems, _ = edge_adjacency(quads)
    inner = elems[:, 1] >= 0
    change = inner & (mesh.phase[elems[:, 0].clip(0)] != mesh.phase[elems[:, 1].clip(0)])
    ce = edges[change]
    scale = mesh.info.get("seed_um", 1.0)
    segs = [(pl[k], pl[k + 1]) for pl in mesh.info.get("interfaces", []) for k in range(len(pl) - 1)]
    total = float(sum(np.linalg.norm(b - a) for a, b in segs))
    off = 0
    if len(ce):
        test = np.concatenate([nodes[ce[:, 0]], nodes[ce[:, 1]], 0.5 * (nodes[ce[:, 0]] + nodes[ce[:, 1]])])
        d = np.full(len(test), np.inf)
        for a, b in segs:
            d = np.minimum(d, _point_segment_distance(test, np.asarray(a), np.asarray(b)))
        bad = (d > 1e-6 * scale).reshape(3, -1).any(axis=0)
        off = int(bad.sum())
    covered = float(np.linalg.norm(nodes[ce[:, 1]] - nodes[ce[:, 0]], axis=1).sum()) if len(ce) else 0.0
    return dict(straddling=straddling, off_interface=off, interface_length=total,
                covered_length=covered, covered_fraction=covered / total if total > 0 else 1.0)


def flat_top(mesh) -> bool:
    """No node above the top, and boundary edges on y = top span the zone's top width."""
    nodes = mesh.nodes_um
    y0 = mesh.info["y_top_um"]
    if nodes[:, 1].max() > y0:
        return False
    edges, elems, _ = edge_adjacency(mesh.quads)
    bnd = edges[elems[:, 1] < 0]
    on = (nodes[bnd[:, 0], 1] == y0) & (nodes[bnd[:, 1], 1] == y0)
    top_len = np.abs(nodes[bnd[on, 1], 0] - nodes[bnd[on, 0], 0]).sum()
    top_nodes = nodes[nodes[:, 1] == y0, 0]
    width = top_nodes.max() - top_nodes.min()
    return bool(abs(top_len - width) < 1e-9 * max(width, 1.0))


def quality_report(mesh, wave_speed_m_per_s=None) -> dict:
    """All checks of issue 6 for one mesh, as plain numbers."""
    ang = element_angles_deg(mesh.nodes_um, mesh.quads)
    asp = aspect_ratio(mesh.nodes_um, mesh.quads)
    area = signed_areas(mesh.nodes_um, mesh.quads)
    conf = conformity(mesh)
    return dict(theta_deg=mesh.info["theta_deg"], mesher=mesh.info["mesher"], n_elements=mesh.n_elements,
                n_nodes=mesh.n_nodes, min_angle_deg=float(ang.min()), max_angle_deg=float(ang.max()),
                max_aspect=float(asp.max()), min_area_um2=float(area.min()), inverted=int((area <= 0).sum()),
                straddling=int(len(conf["straddling"])), off_interface=conf["off_interface"],
                covered_fraction=conf["covered_fraction"], flat_top=flat_top(mesh),
                stable_dt_s=stable_time_step(mesh, wave_speed_m_per_s),
                min_char_length_um=float(characteristic_lengths(mesh.nodes_um, mesh.quads).min()),
                kinked_area_um2=mesh.info.get("kinked_area_um2", 0.0),
                snapped_area_um2=mesh.info.get("snapped_area_um2", 0.0))
