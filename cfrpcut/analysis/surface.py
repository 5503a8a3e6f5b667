"""Machined surface behind the tool: bouncing back, actual depth of cut, recovery, damage depth.

DESIGN.md "Bouncing back" and "Where SPH material ends"; equations in docs/analysis.md.
Pure functions of numpy arrays; every length in µm in the scene frame (y = 0 at the top
surface, +y out of it; frames store metres: multiply `position_m` by 1e6).

- **Material still connected to the bulk**: the component(s) of a connectivity graph that
  contain an anchor node (the fixed bottom layer). SPH: particles closer than `link_um`
  (default 1.5 spacings: the diagonal neighbour of a square lattice is at √2 = 1.41 s, so
  an intact lattice, even stretched by 6 %, stays one component, while a crack or a chip
  lifted by half a spacing breaks the link); FEM: nodes sharing a live element (continuum
  and intact cohesive elements, so that the duplicated interface nodes stay connected
  until the interface fails).
- **y_surface(x)** per x-bin = top of that material in the bin, plus the per-node offset
  (SPH: half the spacing, the particle's extent above its centre; FEM: 0). With `max_gap_um`
  the top is that of the column walked up from the bin's lowest node until the first
  vertical gap > max_gap_um, so a chip curled back over the surface (still attached far
  ahead) is not taken for the surface; given which nodes started below the cutting plane
  (`uncut`), the walk goes on across a gap over workpiece material, so a layer lifted over
  a subsurface crack is (`lowest_run_mask`).
- **Window**: `window_um` (10 µm) long, ending `flank_contact_length_um(bb, γ)` behind the
  edge (the recovered surface touches the flank over that length), re-placed with the
  measured bb when it exceeds the expected one.
- bouncing back = mean y_surface − y_tool,min; actual depth of cut = top − mean y_surface.
- origin = mean initial height above the cutting plane of the bins' top nodes (the top of
  their initial extent): how much material from above the plane went under the edge.
- recovery converged when the window's mean y_surface varied by < 0.2 µm (max − min) over
  the last 10 µm of travel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from cfrpcut.scene.rules import MEASURING_WINDOW_UM, flank_contact_length_um

LINK_FACTOR = 1.5  # SPH link distance in spacings (see module docstring)
BIN_FACTOR = 2.0  # SPH x-bin width in spacings: ~2 particles per spacing of height per bin
RECOVERY_TRAVEL_UM = 10.0  # DESIGN.md: change over the last 10 µm of travel ...
RECOVERY_TOL_UM = 0.2  # ... below 0.2 µm
# measure_surface's moves of the window (the bouncing back converges geometrically on a
# surface rising away from the edge less steeply than tan γ; a steeper one never settles)
MAX_REPLACEMENTS = 3
#: SPH damage state is a 0/1 flag per particle (matrix: damaged, fibre: failed) and FEM
#: frames carry the cohesive SDEG per interface node: a node counts as damaged above one
#: half, which also reads a continuous D ∈ [0, 1] as "half failed"
DAMAGE_THRESHOLD = 0.5
#: the frames' phase of EHM material (docs/results-format.md: 0 matrix, 1 fibre, 2 EHM). EHM
#: nodes link the bulk but are never the machined surface (the tool must not touch EHM,
#: DESIGN.md "Scenes"); left out of the column walk, a coarse EHM mesh below the micro zone
#: (node gaps of several micro seeds) cannot end the walk before it reaches the micro zone
EHM_PHASE = 2
#: the column walk goes on across a gap when at least this fraction of the run above it
#: started below the cutting plane (`lowest_run_mask`): a majority, so that a few uncut
#: nodes torn off with a chip do not make it workpiece, nor a few ploughed-under chip
#: nodes a lifted layer chip
UNCUT_RUN_FRACTION = 0.5
#: resolutions next to the fixed far end whose damage is not the cut's (`far_end_x_um`): an
#: SPH particle within one kernel support (2h = 2.6 spacings at h = 1.3) of a fixed particle
#: takes part of its stress from it; for FEM, the element layers beside the fixed face
FAR_END_REACH = 3.0


# --- connectivity -----------------------------------------------------------------------
@njit(cache=True)
def find_root(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@njit(cache=True)
def union_roots(parent, rank, i, j):
    a = find_root(parent, i)
    b = find_root(parent, j)
    if a == b:
        return
    if rank[a] < rank[b]:
        a, b = b, a
    parent[b] = a
    if rank[a] == rank[b]:
        rank[a] += 1


@njit(cache=True)
def _compact(parent, use):
    """Labels 0..k-1 in order of first appearance; -1 where not used."""
    n = parent.shape[0]
    lab = np.full(n, -1, np.int64)
    root_lab = np.full(n, -1, np.int64)
    k = 0
    for i in range(n):
        if not use[i]:
            continue
        r = find_root(parent, i)
        if root_lab[r] < 0:
            root_lab[r] = k
            k += 1
        lab[i] = root_lab[r]
    return lab


@njit(cache=True)
def _label_by_distance(pos, use, link):
    """Union-find over pairs closer than `link`, found through a sorted cell list (cell = link)."""
    n, dim = pos.shape
    parent = np.arange(n)
    rank = np.zeros(n, np.int64)
    idx = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if use[i]:
            idx[m] = i
            m += 1
    idx = idx[:m]
    if m == 0:
        return _compact(parent, use)
    lo = np.empty(3)
    span = np.ones(3, np.int64)
    for d in range(3):
        lo[d] = 0.0
    for d in range(dim):
        lo[d] = 1e300
        hi = -1e300
        for q in range(m):
            v = pos[idx[q], d]
            lo[d] = min(lo[d], v)
            hi = max(hi, v)
        span[d] = int((hi - lo[d]) / link) + 3
    cell = np.zeros((m, 3), np.int64)
    key = np.empty(m, np.int64)
    for q in range(m):
        for d in range(dim):
            cell[q, d] = int((pos[idx[q], d] - lo[d]) / link) + 1
        key[q] = (cell[q, 0] * span[1] + cell[q, 1]) * span[2] + cell[q, 2]
    order = np.argsort(key, kind="mergesort")
    skey = key[order]
    link2 = link * link
    oz = 1 if dim == 3 else 0
    for q in range(m):
        i = idx[q]
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-oz, oz + 1):
                    k = ((cell[q, 0] + dx) * span[1] + cell[q, 1] + dy) * span[2] + cell[q, 2] + dz
                    s = np.searchsorted(skey, k)
                    while s < m and skey[s] == k:
                        qq = order[s]
                        j = idx[qq]
                        if j > i:
                            r2 = 0.0
                            for d in range(dim):
                                t = pos[i, d] - pos[j, d]
                                r2 += t * t
                            if r2 <= link2:
                                union_roots(parent, rank, i, j)
                        s += 1
    return _compact(parent, use)


@njit(cache=True)
def label_elements_within(n_nodes, elements, alive, use):
    """Union-find over live elements, linking only nodes inside `use`; -1 outside or orphan."""
    parent = np.arange(n_nodes)
    rank = np.zeros(n_nodes, np.int64)
    seen = np.zeros(n_nodes, np.bool_)
    for e in range(elements.shape[0]):
        if not alive[e]:
            continue
        first = -1
        for a in range(elements.shape[1]):
            v = elements[e, a]
            if v < 0 or not use[v]:
                continue
            seen[v] = True
            if first < 0:
                first = v
            else:
                union_roots(parent, rank, first, v)
    return _compact(parent, seen)


def link_components(pos_um, link_um: float, mask=None) -> np.ndarray:
    """Connected components of particles (n, 2|3) µm linked when closer than link_um.

    Returns labels (n,) int64 numbered 0..k-1; -1 for particles outside `mask`.
    """
    pos = np.ascontiguousarray(pos_um, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] not in (2, 3):
        raise ValueError(f"positions must be (n, 2) or (n, 3), got {pos.shape}")
    if not link_um > 0.0:
        raise ValueError(f"link_um = {link_um}: must be > 0")
    use = np.ones(pos.shape[0], np.bool_) if mask is None else np.asarray(mask, np.bool_)
    if not np.all(np.isfinite(pos[use])):
        raise ValueError("positions must be finite (a NaN frame cannot be analysed)")
    return _label_by_distance(pos, use, float(link_um))


def element_components(n_nodes: int, elements, alive=None) -> np.ndarray:
    """Connected components of FE nodes sharing a live element.

    elements: (ne, k) int node indices (-1 pads mixed arities; include intact cohesive
    elements so that interfaces stay connected); alive: (ne,) bool. Labels 0..k-1, -1 for
    nodes in no live element (eroded material, removed from the model).
    """
    el = np.ascontiguousarray(elements, dtype=np.int64)
    if el.ndim != 2:
        raise ValueError(f"elements must be (ne, k), got {el.shape}")
    if el.size and el.max() >= n_nodes:
        raise ValueError("element node index out of range")
    al = np.ones(el.shape[0], np.bool_) if alive is None else np.asarray(alive, np.bool_)
    return label_elements_within(int(n_nodes), el, al, np.ones(int(n_nodes), np.bool_))


def connected_to(labels, anchor) -> np.ndarray:
    """Mask of the nodes in the same component as any anchor node (anchor: bool mask or indices)."""
    labels = np.asarray(labels)
    a = np.asarray(anchor)
    anchor_labels = labels[a] if a.dtype != bool else labels[a.astype(bool)]
    anchor_labels = np.unique(anchor_labels[anchor_labels >= 0])
    return np.isin(labels, anchor_labels) & (labels >= 0)


def bottom_anchor(pos_um, thickness_um: float) -> np.ndarray:
    """Mask of the nodes within thickness_um of the lowest one (the fixed bottom layer)."""
    y = np.asarray(pos_um)[:, 1]
    return y <= y.min() + thickness_um


# --- surface ----------------------------------------------------------------------------
def measuring_window_um(tool_x_um: float, flank_contact_um: float,
                        window_um: float = MEASURING_WINDOW_UM) -> tuple[float, float]:
    """(x_lo, x_hi) of the window: `window_um` long, ending `flank_contact_um` behind the edge."""
    x_hi = float(tool_x_um) - float(flank_contact_um)
    return x_hi - float(window_um), x_hi


def lowest_run_mask(pos_um, nodes, x_lo_um: float, x_hi_um: float, bin_um: float,
                    max_gap_um: float | None, uncut=None) -> np.ndarray:
    """Mask of `nodes` in [x_lo, x_hi) that belong to the lowest contiguous run of their x-bin:
    walking up from the bin's lowest node, every node up to the first vertical gap larger
    than max_gap_um (all of the bin's nodes when max_gap_um is None). µm.

    uncut: mask of the nodes that started below the cutting plane. With it, the walk goes on
    across a gap when the run above it is workpiece (at least UNCUT_RUN_FRACTION of its
    nodes uncut): a layer lifted over a subsurface crack is still the machined surface; a
    chip curled back over the surface (material from above the cutting plane) is not."""
    pos = np.asarray(pos_um, dtype=np.float64)
    sel = np.nonzero(np.asarray(nodes, bool) & (pos[:, 0] >= x_lo_um) & (pos[:, 0] < x_hi_um))[0]
    out = np.zeros(pos.shape[0], bool)
    if sel.size == 0:
        return out
    if max_gap_um is None:
        out[sel] = True
        return out
    b = np.floor((pos[sel, 0] - x_lo_um) / bin_um).astype(np.int64)
    y = pos[sel, 1]
    order = np.lexsort((y, b))
    bs, ys = b[order], y[order]
    same = np.zeros(sel.size, bool)
    same[1:] = bs[1:] == bs[:-1]
    # run id per node (in walk order): a new run at every bin start and every gap
    new_run = ~same
    new_run[1:] |= np.diff(ys) > max_gap_um
    run = np.cumsum(new_run) - 1
    first_run = np.maximum.accumulate(np.where(~same, run, 0))  # the bin's lowest run
    if uncut is None:
        keep = run == first_run
    else:
        frac = (np.bincount(run, weights=np.asarray(uncut, bool)[sel[order]].astype(np.float64))
                / np.bincount(run))
        stop = frac < UNCUT_RUN_FRACTION
        stop[run[~same]] = False  # the lowest run of a bin is always the workpiece's
        n_stop = np.cumsum(stop)  # runs that end a walk, counted up to and including each run
        keep = n_stop[run] == n_stop[first_run]
    out[sel[order[keep]]] = True
    return out


def surface_profile(pos_um, bulk, x_lo_um: float, x_hi_um: float, bin_um: float,
                    offset_um: float, max_gap_um: float | None = None, uncut=None):
    """y_surface per x-bin in [x_lo, x_hi] (µm): top of the `bulk` nodes + offset.

    Returns (bin centres (nb,), y_surface (nb,)), NaN in empty bins. With max_gap_um the
    top is that of the column walked up from the bin's lowest node to the first vertical
    gap larger than max_gap_um, or on across it over workpiece (`lowest_run_mask`, `uncut`).
    """
    centres, ys, _ = _profile(pos_um, bulk, x_lo_um, x_hi_um, bin_um, offset_um, max_gap_um, uncut)
    return centres, ys


def _profile(pos_um, bulk, x_lo_um, x_hi_um, bin_um, offset_um, max_gap_um, uncut):
    """`surface_profile` and the index of each bin's top node (−1 in empty bins)."""
    pos = np.asarray(pos_um, dtype=np.float64)
    nb = max(1, int(round((x_hi_um - x_lo_um) / bin_um)))
    width = (x_hi_um - x_lo_um) / nb
    centres = x_lo_um + width * (np.arange(nb) + 0.5)
    member = np.nonzero(lowest_run_mask(pos, bulk, x_lo_um, x_hi_um, width, max_gap_um, uncut))[0]
    ys, top = np.full(nb, np.nan), np.full(nb, -1, np.int64)
    if member.size:
        b = np.clip(np.floor((pos[member, 0] - x_lo_um) / width).astype(np.int64), 0, nb - 1)
        order = np.lexsort((pos[member, 1], b))  # by bin, then up: a bin's top node is its last
        last = order[np.r_[b[order][1:] != b[order][:-1], True]]
        top[b[last]] = member[last]
        ys[b[last]] = pos[member[last], 1]
    return centres, ys + offset_um, top


@dataclass(frozen=True)
class SurfaceMeasure:
    """One frame's measurement (µm). valid is False when the window holds no bulk material
    or reaches before `x_min_um` (not yet machined). origin_um: where the surface material
    started, the mean over the window's bins of its top node's initial height above the
    cutting plane (`start_heights_um`; > 0: material from above the plane that went under
    the edge); NaN when the start heights were not given."""

    mean_surface_um: float
    bouncing_back_um: float
    actual_depth_of_cut_um: float
    window_um: tuple[float, float]
    n_bins: int
    valid: bool
    origin_um: float = float("nan")


def measure_surface(pos_um, bulk, *, tool_x_um: float, tool_y_um: float, top_um: float,
                    clearance_deg: float, expected_bouncing_back_um: float, bin_um: float,
                    offset_um: float, max_gap_um: float | None = None,
                    window_um: float = MEASURING_WINDOW_UM, x_min_um: float | None = None,
                    uncut=None, start_heights=None) -> SurfaceMeasure:
    """Bouncing back and actual depth of cut from nodes already classified as bulk.

    tool_x_um, tool_y_um: the tool's lowest point (reference point of the tool profile);
    top_um: the workpiece's original top surface; the window ends
    flank_contact_length_um(max(expected, measured bb), γ) behind the edge (the expected value
    is the edge radius by default in the callers). Up to MAX_REPLACEMENTS re-placements; a
    window that is then still closer to the edge than its own bouncing back asks (by more
    than one bin) is not valid. start_heights: per node, the initial height above the cutting
    plane (`start_heights_um`), for `SurfaceMeasure.origin_um`.
    """
    bb_used = max(float(expected_bouncing_back_um), 0.0)
    for _ in range(MAX_REPLACEMENTS + 1):
        win = measuring_window_um(tool_x_um, flank_contact_length_um(bb_used, clearance_deg), window_um)
        _, ys, top = _profile(pos_um, bulk, win[0], win[1], bin_um, offset_um, max_gap_um, uncut)
        ok = np.isfinite(ys)
        mean = float(np.mean(ys[ok])) if ok.any() else float("nan")
        origin = (float(np.mean(np.asarray(start_heights, dtype=np.float64)[top[ok]]))
                  if start_heights is not None and ok.any() else float("nan"))
        # closer to the edge than this bouncing back's flank contact length by more than one
        # bin (the profile's resolution in x): bb above the one used by bin · tan γ
        too_close = mean - tool_y_um > bb_used + bin_um * math.tan(math.radians(clearance_deg))
        valid = bool(ok.any()) and (x_min_um is None or win[0] >= x_min_um) and not too_close
        m = SurfaceMeasure(mean, mean - tool_y_um, top_um - mean, win, int(ok.sum()), valid, origin)
        if not too_close:
            break
        bb_used = m.bouncing_back_um
    return m


def measure_sph(pos_um, spacing_um: float, anchor, *, tool_x_um: float, tool_y_um: float,
                top_um: float, clearance_deg: float, expected_bouncing_back_um: float,
                alive=None, link_factor: float = LINK_FACTOR, bin_factor: float = BIN_FACTOR,
                window_um: float = MEASURING_WINDOW_UM, x_min_um: float | None = None,
                eligible=None, uncut=None, start_heights=None) -> SurfaceMeasure:
    """SPH frame: connectivity by distance (link_factor × spacing), offset ½ spacing.
    eligible: mask of the nodes that may form the surface (default all; the frame adapters
    leave out EHM, EHM_PHASE); every node takes part in the connectivity. uncut: the nodes
    that started below the cutting plane (`lowest_run_mask`); start_heights as in
    `measure_surface`."""
    link = link_factor * spacing_um
    labels = link_components(pos_um, link, alive)
    bulk = connected_to(labels, anchor)
    if eligible is not None:
        bulk = bulk & np.asarray(eligible, bool)
    return measure_surface(pos_um, bulk, tool_x_um=tool_x_um, tool_y_um=tool_y_um, top_um=top_um,
                           clearance_deg=clearance_deg, expected_bouncing_back_um=expected_bouncing_back_um,
                           bin_um=bin_factor * spacing_um, offset_um=0.5 * spacing_um, max_gap_um=link,
                           window_um=window_um, x_min_um=x_min_um, uncut=uncut, start_heights=start_heights)


def measure_fem(pos_um, elements, alive_elements, anchor, *, element_size_um: float, tool_x_um: float,
                tool_y_um: float, top_um: float, clearance_deg: float, expected_bouncing_back_um: float,
                window_um: float = MEASURING_WINDOW_UM, x_min_um: float | None = None,
                eligible=None, uncut=None, start_heights=None) -> SurfaceMeasure:
    """FEM frame: connectivity by shared nodes of live elements, offset 0, bins of one element
    size, column gap 1.5 element sizes (a node column of an intact mesh has gaps of one; hence
    `eligible`, as in `measure_sph`, to leave out a coarser EHM mesh below)."""
    labels = element_components(np.asarray(pos_um).shape[0], elements, alive_elements)
    bulk = connected_to(labels, anchor)
    if eligible is not None:
        bulk = bulk & np.asarray(eligible, bool)
    return measure_surface(pos_um, bulk, tool_x_um=tool_x_um, tool_y_um=tool_y_um, top_um=top_um,
                           clearance_deg=clearance_deg, expected_bouncing_back_um=expected_bouncing_back_um,
                           bin_um=element_size_um, offset_um=0.0, max_gap_um=LINK_FACTOR * element_size_um,
                           window_um=window_um, x_min_um=x_min_um, uncut=uncut, start_heights=start_heights)


def _last_travel(tool_travel_um, mean_surface_um, travel_um: float):
    """(travel, mean) of the valid frames over the last `travel_um`, opened by the frame at or
    just before last − travel (the change is over the whole 10 µm, not over whatever frames
    happen to fall inside it); None when the last frame has no measurement (the last 10 µm
    were not measured) or the valid frames span less than `travel_um`."""
    t = np.asarray(tool_travel_um, dtype=np.float64)
    s = np.asarray(mean_surface_um, dtype=np.float64)
    ok = np.isfinite(s) & np.isfinite(t)
    if ok.sum() < 2 or not ok[-1]:
        return None
    t, s = t[ok], s[ok]
    last = t[-1]
    if t[0] > last - travel_um + 1e-9:
        return None
    k0 = max(int(np.searchsorted(t, last - travel_um + 1e-9, side="right")) - 1, 0)
    return t[k0:], s[k0:]


def recovery_converged(tool_travel_um, mean_surface_um, travel_um: float = RECOVERY_TRAVEL_UM,
                       tol_um: float = RECOVERY_TOL_UM) -> bool:
    """DESIGN.md: the window's mean y_surface changed by < tol (0.2 µm) over the last 10 µm.

    tool_travel_um, mean_surface_um: one value per frame in the order of the run (NaN for
    frames without a valid measurement). False unless the last frame holds a measurement
    and the valid frames span the whole `travel_um`; then max − min over the frames of the
    last `travel_um` (`_last_travel`) is below `tol_um`.
    """
    seg = _last_travel(tool_travel_um, mean_surface_um, travel_um)
    return seg is not None and bool(seg[1].max() - seg[1].min() < tol_um)


def recovery_drift(tool_travel_um, mean_surface_um,
                   travel_um: float = RECOVERY_TRAVEL_UM) -> tuple[float, float]:
    """(drift, standard error) in µm: the least-squares slope of the window's mean y_surface
    against the tool's travel over the frames of the last `travel_um` (as
    `recovery_converged`), times `travel_um` — the fitted change over the last 10 µm.

    A diagnostic beside the flag, not the flag: max − min over more frames of a noisy mean
    grows with their number, while the fitted change estimates the same trend from 3 frames
    or 30 and its standard error falls as frames are added (docs/analysis.md "Recovery
    converged"). NaN where the flag would be False for want of frames; the error is NaN with
    fewer than three frames.
    """
    seg = _last_travel(tool_travel_um, mean_surface_um, travel_um)
    if seg is None:
        return float("nan"), float("nan")
    t, s = seg
    dt = t - t.mean()
    sxx = float(dt @ dt)
    slope = float(dt @ (s - s.mean())) / sxx
    n = t.size
    if n < 3:
        return slope * travel_um, float("nan")
    r = s - s.mean() - slope * dt
    return slope * travel_um, float(np.sqrt((r @ r) / (n - 2) / sxx)) * travel_um


def spread(values) -> tuple[float, float]:
    """(mean, sample standard deviation) of the per-frame bouncing backs; NaN with fewer than
    one / two values."""
    v = np.asarray(values, dtype=np.float64)
    return (float(v.mean()) if v.size else float("nan"),
            float(v.std(ddof=1)) if v.size > 1 else float("nan"))


def damage_depth_um(pos_um, damaged, bulk, cutting_plane_y_um: float, offset_um: float) -> float:
    """Deepest damaged bulk material below the cutting plane (µm, ≥ 0): y_cut − min(y − offset)."""
    pos = np.asarray(pos_um, dtype=np.float64)
    sel = np.asarray(damaged, bool) & np.asarray(bulk, bool)
    if not sel.any():
        return 0.0
    return max(0.0, float(cutting_plane_y_um - (pos[sel, 1].min() - offset_um)))


def damage_depths_um(pos_um, damaged, bulk, cutting_plane_y_um: float, offset_um: float,
                     cut_start_x_um: float, far_end_x_um: float = math.inf) -> tuple[float, float, float]:
    """(in the cut, at the entry, at the far end): `damage_depth_um` of the nodes at
    cut_start_x_um ≤ x < far_end_x_um; of those before cut_start_x_um, where the tool entered
    the workpiece (`cut_start_um`); and of those at or past far_end_x_um, next to the fixed far
    end (`far_end_x_um`)."""
    pos = np.asarray(pos_um, dtype=np.float64)
    damaged = np.asarray(damaged, bool)
    entry = pos[:, 0] < cut_start_x_um
    far = pos[:, 0] >= far_end_x_um
    return tuple(damage_depth_um(pos, damaged & m, bulk, cutting_plane_y_um, offset_um)
                 for m in (~entry & ~far, entry, far))


def deleted_element_depths_um(start_pos_um, elements, deleted, cutting_plane_y_um: float,
                              cut_start_x_um: float, far_end_x_um: float = math.inf) -> tuple[float, float, float]:
    """`damage_depths_um` (in the cut, at the entry, at the far end) of every node of the
    deleted elements at its start position (where the failed matrix and fibre were; FEM's
    failed-element depth)."""
    pos = np.asarray(start_pos_um, dtype=np.float64)
    nodes = np.zeros(pos.shape[0], bool)
    nodes[np.unique(np.asarray(elements)[np.asarray(deleted, bool)])] = True
    return damage_depths_um(pos, nodes, np.ones_like(nodes), cutting_plane_y_um, 0.0, cut_start_x_um,
                            far_end_x_um)


def cut_start_um(scene_attrs) -> float:
    """Where the cut is past its entry transient (µm): the tool's first contact + the depth of
    cut (DESIGN.md's transient). The surface window lies after it, and the damage depth counts
    only the material after it: at the entry face the tool's first impact at the scaled speed
    can fail an isolated particle far below the cut (docs/analysis.md "Damage depth")."""
    return float(scene_attrs["tool_contact_x_um"]) + float(scene_attrs["depth_um"])


def far_end_x_um(scene_attrs) -> float:
    """Where the material next to the workpiece's fixed far end begins (µm): the far face less
    FAR_END_REACH resolutions (and less `fixed_far_end_um`, the fixed layer inside the
    workpiece that SPH results written before 2026-12-25 record: since then the SPH's fixed
    layers lie beyond the far face, as the FEM's fixed face nodes lie on it). The damage depth
    leaves that material out: next to the fixed layer it moves only with the tool's push
    through its neighbours (the measured case is in docs/analysis.md "Damage depth"). +inf
    when the attributes have no `workpiece_length_um`."""
    if "workpiece_length_um" not in scene_attrs:
        return math.inf
    fixed = float(scene_attrs.get("fixed_far_end_um", 0.0))
    return (float(scene_attrs["workpiece_length_um"]) - fixed
            - FAR_END_REACH * float(scene_attrs["resolution_um"]))


# --- adapters for result frames (docs/results-format.md) --------------------------------
def tool_x_of_frame_um(frame, scene) -> float:
    """The tool's lowest point x (µm) in a frame: its `tool_x_m` attribute, else
    `tool_start_um[0]` + its `tool_displacement_m`."""
    if "tool_x_m" in frame:
        return float(frame["tool_x_m"]) * 1e6
    if "tool_displacement_m" in frame:
        return float(np.asarray(scene["tool_start_um"])[0]) + float(frame["tool_displacement_m"]) * 1e6
    raise KeyError("frame has neither a tool_x_m nor a tool_displacement_m attribute")


def frame_anchor(frame, scene_attrs, select=None) -> np.ndarray:
    """The anchor rule of the frame adapters: the alive nodes (FEM: of live elements) within
    one spacing / element size of the lowest. Take it from frame 0 and pass it on (`anchor=`):
    the fixed bottom layer never moves, while in a later frame a loose fragment that fell
    through the workpiece (FEM without self-contact) can be the lowest node."""
    pos = np.asarray(frame["position_m"], dtype=np.float64)[:, :2] * 1e6
    if "elements" in frame and "element_alive" in frame:
        el = np.asarray(frame["elements"], dtype=np.int64)
        alive = np.zeros(pos.shape[0], bool)
        alive[np.unique(el[np.asarray(frame["element_alive"], bool)])] = True
    else:
        alive = np.asarray(frame["alive"], bool) if "alive" in frame else np.ones(pos.shape[0], bool)
    if select is not None:
        alive = alive & np.asarray(select, bool)
    return alive & (pos[:, 1] <= pos[alive, 1].min() + float(scene_attrs["resolution_um"]))


def measure_sph_frame(frame, scene, scene_attrs, select=None, anchor=None, uncut=None,
                      start_heights=None) -> SurfaceMeasure:
    """`measure_sph` on one result frame (read_result(...).frames[i], .scene, .scene_attrs).

    Spacing `resolution_um`; the tool's lowest point at tool_x_of_frame_um and the height of
    `tool_start_um` (the tool travels along x); top y = 0; expected bouncing back = the edge
    radius; the window must lie after the transient (x ≥ tool_contact_x_um + depth_um);
    anchor = the particles within one spacing of the lowest (`frame_anchor`), or the mask
    given (frame 0's: `frame_anchor` says why). `select`: a mask of the nodes to analyse
    (e.g. the SPH particles when FE nodes share the frame). uncut: the nodes that started
    below the cutting plane (`uncut_mask` of frame 0), for the column walk. start_heights:
    `start_heights_um` of frame 0, for the surface's origin.
    """
    pos, alive, s, anchor = _sph_frame_arrays(frame, scene_attrs, select, anchor)
    return measure_sph(pos, s, anchor, tool_x_um=tool_x_of_frame_um(frame, scene),
                       tool_y_um=float(np.asarray(scene["tool_start_um"])[1]), top_um=0.0,
                       clearance_deg=float(scene_attrs["clearance_deg"]),
                       expected_bouncing_back_um=float(scene_attrs["edge_radius_um"]), alive=alive,
                       x_min_um=cut_start_um(scene_attrs),
                       eligible=_not_ehm(frame), uncut=uncut, start_heights=start_heights)


def uncut_mask(frame0, scene_attrs) -> np.ndarray:
    """Nodes of frame 0 (the initial positions) at or below `cutting_plane_y_um`: the material
    the tool leaves in the workpiece (`lowest_run_mask`; the chip's complement, report.chip)."""
    return start_heights_um(frame0, scene_attrs, 0.0) <= 0.0


def start_heights_um(frame0, scene_attrs, offset_um: float) -> np.ndarray:
    """Per node of frame 0 (the initial positions): the initial height of its top above
    `cutting_plane_y_um` (y + offset_um − y_cut; SPH offset ½ spacing, FEM 0), for
    `SurfaceMeasure.origin_um`."""
    y0 = np.asarray(frame0["position_m"], dtype=np.float64)[:, 1] * 1e6
    return y0 + float(offset_um) - float(scene_attrs["cutting_plane_y_um"])


def _not_ehm(frame):
    """Nodes that may be the machined surface: not EHM (EHM_PHASE), when the frame has `phase`."""
    return None if "phase" not in frame else np.asarray(frame["phase"]) != EHM_PHASE


def _sph_frame_arrays(frame, scene_attrs, select=None, anchor=None):
    pos = np.asarray(frame["position_m"], dtype=np.float64)[:, :2] * 1e6
    alive = np.asarray(frame["alive"], bool) if "alive" in frame else np.ones(pos.shape[0], bool)
    if select is not None:
        alive = alive & np.asarray(select, bool)
    s = float(scene_attrs["resolution_um"])
    anchor = frame_anchor(frame, scene_attrs, select) if anchor is None else alive & np.asarray(anchor, bool)
    return pos, alive, s, anchor


def damage_depths_sph_frame(frame, scene_attrs, select=None, anchor=None) -> tuple[float, float, float]:
    """`damage_depths_um` (in the cut, at the entry, at the far end) of one SPH result frame:
    particles whose `damage` exceeds DAMAGE_THRESHOLD, in the bulk (linked to the anchor as in
    `measure_sph_frame`), offset ½ spacing, below `cutting_plane_y_um`, split at
    `cut_start_um` and `far_end_x_um`. NaN when the frame has no damage field."""
    if "damage" not in frame:
        return float("nan"), float("nan"), float("nan")
    pos, alive, s, anchor = _sph_frame_arrays(frame, scene_attrs, select, anchor)
    bulk = connected_to(link_components(pos, LINK_FACTOR * s, alive), anchor)
    damaged = np.asarray(frame["damage"], dtype=np.float64) > DAMAGE_THRESHOLD
    return damage_depths_um(pos, damaged, bulk, float(scene_attrs["cutting_plane_y_um"]), 0.5 * s,
                            cut_start_um(scene_attrs), far_end_x_um(scene_attrs))


def fem_links(frame, extra_elements, extra_alive):
    el = np.asarray(frame["elements"], dtype=np.int64)
    ea = np.asarray(frame["element_alive"], bool)
    if extra_elements is None or len(extra_elements) == 0:
        return el, ea, el, ea
    xe = np.asarray(extra_elements, dtype=np.int64)
    xa = np.ones(xe.shape[0], bool) if extra_alive is None else np.asarray(extra_alive, bool)
    k = max(el.shape[1], xe.shape[1])
    pad = lambda a: np.pad(a, ((0, 0), (0, k - a.shape[1])), constant_values=-1)  # noqa: E731
    return el, ea, np.vstack([pad(el), pad(xe)]), np.concatenate([ea, xa])


def _fem_anchor(frame, scene_attrs, el, ea, anchor):
    live = np.zeros(np.asarray(frame["position_m"]).shape[0], bool)
    live[np.unique(el[ea])] = True
    return frame_anchor(frame, scene_attrs) if anchor is None else live & np.asarray(anchor, bool)


def measure_fem_frame(frame, scene, scene_attrs, extra_elements=None, extra_alive=None,
                      anchor=None, uncut=None, start_heights=None) -> SurfaceMeasure:
    """`measure_fem` on one FEM result frame (`elements`, `element_alive`, `position_m`).

    extra_elements (k, ≤ 4) with extra_alive (k,): further node links of the connectivity —
    the intact cohesive elements and the tie (slave, master, master) triples, which the
    frames do not hold; without them the layers of the micro zone (separate meshes joined by
    cohesive elements and tied to the EHM zone) are not connected to the bottom anchor.
    Element size `resolution_um`; tool, top, window and anchor as in `measure_sph_frame`
    (anchor: the nodes of live elements within one element size of the lowest, `frame_anchor`,
    or the mask given; uncut and start_heights as there)."""
    pos = np.asarray(frame["position_m"], dtype=np.float64)[:, :2] * 1e6
    el, ea, links, alive = fem_links(frame, extra_elements, extra_alive)
    h = float(scene_attrs["resolution_um"])
    anchor = _fem_anchor(frame, scene_attrs, el, ea, anchor)
    return measure_fem(pos, links, alive, anchor, element_size_um=h, tool_x_um=tool_x_of_frame_um(frame, scene),
                       tool_y_um=float(np.asarray(scene["tool_start_um"])[1]), top_um=0.0,
                       clearance_deg=float(scene_attrs["clearance_deg"]),
                       expected_bouncing_back_um=float(scene_attrs["edge_radius_um"]),
                       x_min_um=cut_start_um(scene_attrs),
                       eligible=_not_ehm(frame), uncut=uncut, start_heights=start_heights)


def damage_depths_fem_frame(frame, scene_attrs, extra_elements=None, extra_alive=None,
                            element_alive0=None, anchor=None) -> tuple[float, float, float]:
    """`damage_depths_um` (in the cut, at the entry, at the far end; split at `cut_start_um`
    and `far_end_x_um`) of one FEM result
    frame, offset 0: the bulk nodes (connectivity as in
    `measure_fem_frame`) that belong to a deleted element or whose `damage` (the cohesive SDEG
    of interface nodes) exceeds DAMAGE_THRESHOLD; in FEM failed material is deleted (matrix at
    its ultimate point, fibre at its strength) and interface damage is the cohesive SDEG (damage,
    not debonding: analysis/debond.py).
    element_alive0: the elements alive at the start (frame 0); elements absent from the start
    (removed with the mesh, e.g. `fem.method.clipped_elements`) are not damage."""
    pos = np.asarray(frame["position_m"], dtype=np.float64)[:, :2] * 1e6
    el, ea, links, alive = fem_links(frame, extra_elements, extra_alive)
    anchor = _fem_anchor(frame, scene_attrs, el, ea, anchor)
    bulk = connected_to(element_components(pos.shape[0], links, alive), anchor)
    damaged = np.zeros(pos.shape[0], bool)
    deleted = ~ea if element_alive0 is None else (~ea & np.asarray(element_alive0, bool))
    if deleted.any():
        damaged[np.unique(el[deleted])] = True
    if "damage" in frame:
        damaged |= np.asarray(frame["damage"], dtype=np.float64) > DAMAGE_THRESHOLD
    return damage_depths_um(pos, damaged, bulk, float(scene_attrs["cutting_plane_y_um"]), 0.0,
                            cut_start_um(scene_attrs), far_end_x_um(scene_attrs))
