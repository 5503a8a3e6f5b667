"""Chip morphology of one frame (issue 7; docs/analysis.md "Chip morphology").

Pure functions of numpy arrays; lengths in µm in the scene frame (frames store metres:
× 1e6), masses in any unit (only fractions are used).

The chip is the material that started above the cutting plane (initial y > y_cut) and is
now behind the edge (x < x_tool, the tool's lowest point) or on the rake face: within
`contact_um` of the tool surface (the tool's signed distance), or lifted above the original
top surface by more than half of `contact_um` (the chip's body beyond its contact layer:
uncut material never rises above the top; half a link distance leaves room for the elastic
bulge ahead of the rake face and for the SPH centres half a spacing below it), excluding the machined
workpiece: behind the edge, the bulk-connected material in the lowest contiguous run of
each x-bin (surface.lowest_run_mask, on across a gap over a layer of mostly uncut material)
is the machined surface, even where it started above the cutting plane (the material below
the stagnation point of the edge is ploughed under the tool and springs back into the
surface; it is not chip). The chip is split into
connected fragments, the one still attached to the workpiece included (connectivity
restricted to chip material: SPH particles closer than the link distance; FE nodes sharing
a live element, nodes of no live element being eroded material, removed):

- continuous  if the largest fragment holds ≥ 80 % of the chip mass,
- powder      if no fragment holds ≥ 10 %,
- segmented   otherwise; "none" when there is no chip material.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrpcut.engine.tool_sdf import tool_sdf_many
from cfrpcut.analysis.surface import (
    BIN_FACTOR,
    LINK_FACTOR,
    connected_to,
    element_components,
    label_elements_within,
    link_components,
    lowest_run_mask,
)

CONTINUOUS_MIN_FRACTION = 0.80  # issue 7: largest fragment ≥ 80 % of the chip mass
POWDER_MAX_FRACTION = 0.10  # issue 7: no fragment ≥ 10 %


@dataclass(frozen=True)
class ChipResult:
    morphology: str  # "continuous" | "segmented" | "powder" | "none"
    chip_mass: float
    n_fragments: int
    largest_fraction: float
    fractions: tuple[float, ...]  # fragment mass fractions, largest first
    attached_fraction: float  # fraction of the fragment(s) connected to the workpiece


def classify(fractions) -> str:
    """Morphology class from fragment mass fractions (summing to 1)."""
    f = np.asarray(fractions, dtype=np.float64)
    if f.size == 0:
        return "none"
    top = float(f.max())
    if top >= CONTINUOUS_MIN_FRACTION:
        return "continuous"
    if top < POWDER_MAX_FRACTION:
        return "powder"
    return "segmented"


def chip_mask(pos0_um, pos_um, *, cutting_plane_y_um: float, top_um: float, tool_x_um: float, tool_y_um: float,
              tool_geom_um, bulk, contact_um: float, bin_um: float, max_gap_um: float | None,
              alive=None) -> np.ndarray:
    """Nodes of the chip (see the module docstring). bulk: mask of the nodes connected to the
    fixed bottom; tool_geom_um: the tool's `geom` array in µm (scene `tool_geom_um`)."""
    p0 = np.asarray(pos0_um, dtype=np.float64)
    p = np.ascontiguousarray(pos_um, dtype=np.float64)
    started_above = p0[:, 1] > cutting_plane_y_um
    ok = started_above if alive is None else started_above & np.asarray(alive, bool)
    phi, _ = tool_sdf_many(np.ascontiguousarray(p[:, :2]), float(tool_x_um), float(tool_y_um),
                           np.asarray(tool_geom_um, dtype=np.float64))
    behind = p[:, 0] < tool_x_um
    on_rake = (phi < contact_um) | (p[:, 1] > top_um + 0.5 * contact_um)
    x_lo = float(np.min(p[:, 0])) - bin_um
    workpiece = lowest_run_mask(p, bulk, x_lo, float(tool_x_um), bin_um, max_gap_um, ~started_above)
    return ok & (behind | on_rake) & ~workpiece


def fragments(chip, masses, labels_within_chip) -> tuple[np.ndarray, np.ndarray]:
    """(fragment label per chip node, fragment masses) from labels computed on the chip only."""
    lab = np.asarray(labels_within_chip)
    sel = np.asarray(chip, bool) & (lab >= 0)
    if not sel.any():
        return lab, np.zeros(0)
    m = np.bincount(lab[sel], weights=np.asarray(masses, dtype=np.float64)[sel])
    return lab, m


def _result(chip, lab, masses, bulk_labels_attached) -> ChipResult:
    lab, m = fragments(chip, masses, lab)
    total = float(m.sum())
    if total <= 0.0:
        return ChipResult("none", 0.0, 0, 0.0, (), 0.0)
    frac = np.sort(m / total)[::-1]
    attached = 0.0
    if bulk_labels_attached is not None and bulk_labels_attached.size:
        att = np.unique(bulk_labels_attached[bulk_labels_attached >= 0])
        attached = float(m[att].sum() / total)
    return ChipResult(classify(frac), total, int(m.size), float(frac[0]),
                      tuple(float(f) for f in frac), attached)


def morphology_sph(pos0_um, pos_um, masses, spacing_um: float, anchor, *, cutting_plane_y_um: float, top_um: float,
                   tool_x_um: float, tool_y_um: float, tool_geom_um, alive=None,
                   link_factor: float = LINK_FACTOR, bin_factor: float = BIN_FACTOR) -> ChipResult:
    """SPH frame: particles linked closer than link_factor × spacing (1.5), rake contact
    within one link distance of the tool, x-bins of bin_factor × spacing."""
    link = link_factor * spacing_um
    labels = link_components(pos_um, link, alive)
    bulk = connected_to(labels, anchor)
    chip = chip_mask(pos0_um, pos_um, cutting_plane_y_um=cutting_plane_y_um, top_um=top_um, tool_x_um=tool_x_um,
                     tool_y_um=tool_y_um, tool_geom_um=tool_geom_um, bulk=bulk, contact_um=link,
                     bin_um=bin_factor * spacing_um, max_gap_um=link, alive=alive)
    lab = link_components(pos_um, link, chip)
    # a chip fragment is attached when it is in the bulk's component of the full graph
    attached = lab[chip & bulk]
    return _result(chip, lab, masses, attached)


def morphology_fem(pos0_um, pos_um, masses, elements, alive_elements, anchor, *, element_size_um: float,
                   cutting_plane_y_um: float, top_um: float, tool_x_um: float, tool_y_um: float,
                   tool_geom_um) -> ChipResult:
    """FEM frame: nodes sharing a live element (include intact cohesive elements), rake
    contact within 1.5 element sizes, x-bins of one element size; nodes of no live element
    are eroded and left out."""
    n = np.asarray(pos_um).shape[0]
    el = np.ascontiguousarray(elements, dtype=np.int64)
    al = np.ones(el.shape[0], np.bool_) if alive_elements is None else np.asarray(alive_elements, np.bool_)
    labels = element_components(n, el, al)
    bulk = connected_to(labels, anchor)
    in_live = labels >= 0
    gap = LINK_FACTOR * element_size_um
    chip = chip_mask(pos0_um, pos_um, cutting_plane_y_um=cutting_plane_y_um, top_um=top_um, tool_x_um=tool_x_um,
                     tool_y_um=tool_y_um, tool_geom_um=tool_geom_um, bulk=bulk, contact_um=gap,
                     bin_um=element_size_um, max_gap_um=gap, alive=in_live)
    lab = label_elements_within(n, el, al, chip.astype(np.bool_))
    chip = chip & (lab >= 0)
    attached = lab[chip & bulk]
    return _result(chip, lab, masses, attached)


def phase_masses(phase) -> np.ndarray:
    """Relative SPH particle masses from the phase (0 matrix, 1 fibre, 2 EHM): on a uniform
    lattice every particle has the same volume, so mass ∝ density (kg/m³, materials/data.py)."""
    from cfrpcut.materials.data import EHM_DENSITY_KG_PER_M3, FIBRE_DENSITY_KG_PER_M3, MATRIX_DENSITY_KG_PER_M3

    rho = np.array([MATRIX_DENSITY_KG_PER_M3, FIBRE_DENSITY_KG_PER_M3, EHM_DENSITY_KG_PER_M3])
    ph = np.asarray(phase, dtype=np.int64)
    if ph.size and (ph.min() < 0 or ph.max() > 2):
        raise ValueError("phase must be 0 (matrix), 1 (fibre) or 2 (EHM)")
    return rho[ph]


def morphology_sph_frame(frame0, frame, scene, scene_attrs, select=None) -> ChipResult:
    """`morphology_sph` on a result frame, frame0 giving the initial positions (frame 0);
    masses from the phase (`phase_masses`); tool and spacing as `surface.measure_sph_frame`."""
    from cfrpcut.analysis.surface import tool_x_of_frame_um

    pos0 = np.asarray(frame0["position_m"], dtype=np.float64)[:, :2] * 1e6
    pos = np.asarray(frame["position_m"], dtype=np.float64)[:, :2] * 1e6
    if pos0.shape != pos.shape:
        raise ValueError("frame0 and frame have different node counts")
    alive = np.asarray(frame["alive"], bool) if "alive" in frame else np.ones(pos.shape[0], bool)
    if select is not None:
        alive = alive & np.asarray(select, bool)
    s = float(scene_attrs["resolution_um"])
    anchor = alive & (pos[:, 1] <= pos[alive, 1].min() + s)
    return morphology_sph(pos0, pos, phase_masses(frame["phase"]), s, anchor,
                          cutting_plane_y_um=float(scene_attrs["cutting_plane_y_um"]), top_um=0.0,
                          tool_x_um=tool_x_of_frame_um(frame, scene),
                          tool_y_um=float(np.asarray(scene["tool_start_um"])[1]),
                          tool_geom_um=np.asarray(scene["tool_geom_um"], dtype=np.float64), alive=alive)
