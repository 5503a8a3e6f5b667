"""Where each fibre layer first fails in a cut: at the tool, or bent below the plane.

The paper's FEM at θ = 90° cuts the fibre "at the contact point with the tool" and observes
"no bending failure, usually taking place below the cutting plane" (section 4.1.1, Type IV);
its SPH shows "a fibre failure due to compression at the contact point" and "the same
mechanism" (section 4.2). Per fibre layer the tool has passed: the median initial height,
above the cutting plane, of the fibre items (FEM: elements, deleted; SPH: particles,
damaged) that fail in the first frame interval in which any of the layer's do while the
tool is within reach; below −`BELOW_UM` it was bent to failure below the plane. The rules
and their reasons: docs/analysis.md "Fibre layers: cut at the contact or bent below the plane".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrpcut.scene.layout import FIBRE

#: below the cutting plane by more than this (µm): the tool's edge, whose lowest point is on
#: the plane, indents the material under it by about a micrometre, so a failure at the
#: contact can lie just under the plane. Half the paper's 5 µm edge radius. In the 90° runs
#: of docs/fem.md "How the 90° fibre layers first fail" the heights cluster at −1.5 to +14
#: µm (the contact) and −18 to −8 µm (the root), 11 of 163 lie between −8 and −2 µm, and
#: the share below moves by 0.03 for thresholds from 1 to 5 µm.
BELOW_UM = 2.5
#: how far ahead of the tool a layer's first failure is looked for, in fibre periods along
#: the cut: the matrix between the 90° layers that the tool bends fails a median 10–16 µm
#: (about one period) ahead of its tip (docs/fem.md "Why the 90° forces fall with the
#: seed"); failures farther ahead are the far face's or the tie's, not the cut's
REACH_PERIODS = 2.0


@dataclass(frozen=True)
class LayerFailures:
    heights_um: np.ndarray   # per failed layer: median initial height of its first deletions above the plane
    crossing_x_um: np.ndarray  # where those layers cross the cutting plane
    n_reached: int           # layers the tool passed (failed or not)

    @property
    def n_failed(self) -> int:
        return int(self.heights_um.size)

    @property
    def share_below(self) -> float:
        """The share of the failed layers that failed first below the plane (NaN: none failed)."""
        return float(np.mean(self.heights_um < -BELOW_UM)) if self.heights_um.size else float("nan")


def crosses_plane(fibre_axis) -> bool:
    """Whether layers along this axis cross the cutting plane (not parallel to the cut)."""
    a = np.asarray(fibre_axis, dtype=np.float64)[:2]
    return bool(abs(a[1]) >= 1e-6 * np.hypot(a[0], a[1]))


def fibre_layers(centroids_um: np.ndarray, fibre_axis, gap_um: float) -> np.ndarray:
    """Layer index per centroid (0, 1, … in order across the fibres): split where the sorted
    distance across the fibre axis jumps by more than gap_um."""
    a = np.asarray(fibre_axis, dtype=np.float64)[:2]
    n = np.array([-a[1], a[0]]) / np.hypot(a[0], a[1])
    s = np.asarray(centroids_um, dtype=np.float64) @ n
    order = np.argsort(s, kind="stable")
    layer = np.empty(s.size, dtype=np.int64)
    layer[order] = np.cumsum(np.r_[0, np.diff(s[order]) > gap_um])
    return layer


def first_failures(points_um, failed, tool_x_um, fibre_axis, cutting_plane_y_um: float,
                   cut_start_um: float, gap_um: float, reach_um: float) -> LayerFailures:
    """Layer by layer, the height of the first fibre failures (module docstring).

    points_um: (m, 2) initial positions of the fibre items (FEM element centroids, SPH
    particles); failed: (k, m) bool, the items failed by each of k frames (once failed,
    failed for good); tool_x_um: (k,) the tool's lowest point in each frame."""
    c = np.asarray(points_um, dtype=np.float64)[:, :2]
    failed = np.asarray(failed, dtype=bool)
    tx = np.asarray(tool_x_um, dtype=np.float64)
    a = np.asarray(fibre_axis, dtype=np.float64)[:2]
    if not crosses_plane(a):
        raise ValueError("fibre layers parallel to the cut do not cross the cutting plane")
    layer = fibre_layers(c, a, gap_um)
    heights, crossings, reached = [], [], 0
    for L in range(layer.max() + 1 if layer.size else 0):
        m = layer == L
        # the layer's centreline point on the cutting plane (its points' mean, along the axis)
        cm = c[m].mean(axis=0)
        xc = cm[0] + (cutting_plane_y_um - cm[1]) * a[0] / a[1]
        if xc < cut_start_um or xc > tx[-1]:
            continue
        reached += 1
        new = failed[1:, m] & ~failed[:-1, m]        # failed between frame k and k + 1
        for k in range(new.shape[0]):
            if tx[k + 1] >= xc - reach_um and new[k].any():
                heights.append(float(np.median(c[m][new[k], 1])) - cutting_plane_y_um)
                crossings.append(xc)
                break
    order = np.argsort(crossings, kind="stable")   # along the cut
    return LayerFailures(np.asarray(heights)[order], np.asarray(crossings)[order], reached)


def _fibre_items(frames, elements):
    """(initial positions µm, failed per frame) of the fibre items, or None: FEM frames
    (`element_alive`, `element_phase`, the mesh as `elements` or given) give element
    centroids and deletion; SPH frames (`phase`, `damage`) give particles and their damage
    flag (the fibre's `damaged`, materials/fibre.py; above `surface.DAMAGE_THRESHOLD`) or
    their removal as debris (`alive`)."""
    first = frames[0]
    pos0 = np.asarray(first["position_m"], dtype=np.float64)[:, :2] * 1e6
    el = first.get("elements", elements)
    if el is not None or "element_alive" in first:   # FEM: its node `phase`/`damage` are not these
        if el is None or "element_alive" not in first or "element_phase" not in first:
            return None
        fib = np.nonzero(np.asarray(first["element_phase"]) == FIBRE)[0]
        points = pos0[np.asarray(el, dtype=np.int64)[fib]].mean(axis=1)
        failed = np.array([~np.asarray(frames[i]["element_alive"], bool)[fib] for i in range(len(frames))])
        return points, failed
    if "phase" in first and "damage" in first:
        from cfrpcut.analysis.surface import DAMAGE_THRESHOLD
        fib = np.nonzero(np.asarray(first["phase"]) == FIBRE)[0]
        failed = []
        for i in range(len(frames)):
            fr = frames[i]
            f = np.asarray(fr["damage"], dtype=np.float64)[fib] > DAMAGE_THRESHOLD
            if "alive" in fr:
                f |= ~np.asarray(fr["alive"], bool)[fib]
            failed.append(f)
        return pos0[fib], np.array(failed)
    return None


def first_failures_of_frames(frames, scene_attrs, elements=None, scene=None) -> LayerFailures | None:
    """`first_failures` from a result's frames (FEM or SPH, `_fibre_items`; the tool's x as
    `surface.tool_x_of_frame_um` reads it with `scene`) and its scene attributes; None where
    the frames lack those fields, there are fewer than two, or the layers do not cross the
    plane."""
    from cfrpcut.analysis.surface import cut_start_um, tool_x_of_frame_um

    if len(frames) < 2:
        return None
    axis = np.asarray(scene_attrs["fibre_axis"], dtype=np.float64)
    if not crosses_plane(axis):
        return None
    items = _fibre_items(frames, elements)
    if items is None:
        return None
    tx = np.array([tool_x_of_frame_um(frames[i], scene or {}) for i in range(len(frames))])
    h = float(scene_attrs["resolution_um"])
    gap = 0.5 * float(scene_attrs["matrix_gap_um"]) + h
    reach = REACH_PERIODS * float(scene_attrs["period_along_cut_um"])
    return first_failures(*items, tx, axis, float(scene_attrs["cutting_plane_y_um"]),
                          cut_start_um(scene_attrs), gap, reach)


__all__ = ["BELOW_UM", "REACH_PERIODS", "LayerFailures", "crosses_plane", "fibre_layers", "first_failures",
           "first_failures_of_frames"]
