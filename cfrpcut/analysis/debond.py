"""Debonding along the fibre–matrix interfaces of an FEM result (the paper's Figure 15(b)).

The paper reports, at θ = 135°, interface damage down to ~48 µm below the cutting plane and
"a maximum debonding length of ~17 µm" (section 4.1.1). Two figures answer that here:

* the **longest debond**: the longest run of consecutive debonded cohesive elements along one
  interface, summed over their reference lengths (two elements are consecutive when they share
  a node);
* the **debond depth**: the deepest reference point of a debonded element below the cutting
  plane.

"Debonded" is the set `fem.method.debonded_length_m` sums: fully damaged (SDEG = 1 at both
points) or failed by connectivity. Not the damage depth's "damaged" (docs/analysis.md): a
cohesive element's SDEG passes 0.5 at twice its initiation opening, with its traction still at
peak (docs/fem.md "Interface damage and debonding at 135°").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrpcut.analysis.surface import element_components


@dataclass(frozen=True)
class Debonding:
    longest_um: float     # longest run along one interface (0 when nothing debonded)
    depth_um: float       # deepest debonded point below the cutting plane (0 when none, or above it)
    n_runs: int
    total_um: float

    def as_dict(self) -> dict:
        return {"debond_longest_um": self.longest_um, "debond_depth_um": self.depth_um,
                "debond_runs": self.n_runs}


def debonding(ref_pos_um, cohesive_nodes, lengths_um, debonded, cutting_plane_y_um: float) -> Debonding:
    """Runs of debonded cohesive elements (reference configuration, µm).

    ref_pos_um: (n, 2) node positions at the start; cohesive_nodes: (k, 4) node indices (a_m,
    b_m, a_f, b_f: its two faces' ends); lengths_um: (k,); debonded: (k,) bool."""
    pos = np.asarray(ref_pos_um, dtype=np.float64)
    cn = np.asarray(cohesive_nodes, dtype=np.int64).reshape(-1, 4)
    ln = np.asarray(lengths_um, dtype=np.float64)
    sel = np.asarray(debonded, dtype=bool)
    if not (cn.shape[0] == ln.size == sel.size):
        raise ValueError(f"cohesive nodes {cn.shape[0]}, lengths {ln.size}, flags {sel.size}: lengths differ")
    if not sel.any():
        return Debonding(0.0, 0.0, 0, 0.0)
    gone = cn[sel]
    # one face (the matrix side) is enough: consecutive elements share its nodes, and the
    # twins of a split node are distinct nodes, so two interfaces are never joined
    labels = element_components(pos.shape[0], gone[:, :2])[gone[:, 0]]
    _, run = np.unique(labels, return_inverse=True)
    per_run = np.bincount(run, weights=ln[sel])
    depth = float(cutting_plane_y_um - pos[gone.ravel(), 1].min())
    return Debonding(float(per_run.max()), max(depth, 0.0), int(per_run.size), float(ln[sel].sum()))


def debonding_of_frames(first, last, cutting_plane_y_um: float) -> Debonding | None:
    """`debonding` from two FEM result frames (docs/results-format.md): the cohesive elements
    are the 4-node rows of `links`, debonded where `links_intact` is false, measured on the
    first frame's positions. None when the frames hold no links (files written before them)."""
    if "links" not in last or "links_intact" not in last:
        return None
    links = np.asarray(last["links"], dtype=np.int64)
    coh = links[:, 3] >= 0            # the tie's rows are triples, padded with -1
    pos = np.asarray(first["position_m"], dtype=np.float64)[:, :2] * 1e6
    cn = links[coh]
    lengths = np.linalg.norm(pos[cn[:, 1]] - pos[cn[:, 0]], axis=1)
    return debonding(pos, cn, lengths, ~np.asarray(last["links_intact"], bool)[coh], cutting_plane_y_um)


__all__ = ["Debonding", "debonding", "debonding_of_frames"]
