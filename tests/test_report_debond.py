"""The debonding figures (analysis/debond.py): longest run along one interface, and its depth."""

import math

import numpy as np
import pytest

from cfrpcut.analysis.debond import debonding
from cfrpcut.fem import mesh as fm
from cfrpcut.fem.cohesive_mesh import split_interfaces


def strip_interface(n_el, y, first_node):
    """A straight interface of n_el unit cohesive elements at height y: matrix-side nodes
    first_node.., fibre-side twins after them; returns (positions, (n_el, 4) nodes)."""
    xs = np.arange(n_el + 1, dtype=float)
    pos = np.vstack([np.column_stack([xs, np.full_like(xs, y)])] * 2)
    m = first_node + np.arange(n_el + 1)
    f = m + n_el + 1
    return pos, np.column_stack([m[:-1], m[1:], f[:-1], f[1:]])


def test_runs_on_two_interfaces_with_gaps():
    pa, ca = strip_interface(10, -20.0, 0)
    pb, cb = strip_interface(6, -30.0, 22)  # the next interface, 10 µm lower
    pos = np.vstack([pa, pb])
    cn = np.vstack([ca, cb])
    deb = np.zeros(16, bool)
    deb[[2, 3, 4, 5, 6]] = True     # a run of 5 on the upper interface
    deb[[8, 9]] = True              # and one of 2, after an intact element
    deb[[10, 11, 12, 13]] = True    # a run of 4 on the lower one, touching neither
    d = debonding(pos, cn, np.ones(16), deb, cutting_plane_y_um=-15.0)
    assert (d.longest_um, d.n_runs, d.total_um) == (5.0, 3, 11.0)
    assert d.depth_um == 15.0       # the lower interface lies 15 µm below the plane
    none = debonding(pos, cn, np.ones(16), np.zeros(16, bool), -15.0)
    assert (none.longest_um, none.depth_um, none.n_runs) == (0.0, 0.0, 0)
    with pytest.raises(ValueError):
        debonding(pos, cn, np.ones(15), deb, -15.0)


@pytest.mark.parametrize("theta", [45.0, 135.0])
def test_whole_interfaces_of_a_fibre_mesh(theta):
    """Every cohesive element debonded: each interface is one run, as long as the interface.

    The expected runs come from geometry alone: the cohesive elements grouped by the offset
    of their midpoint along the fibres' normal (the interfaces are parallel lines)."""
    cm = split_interfaces(fm.micro_zone_mesh(theta, 40.0, 12.0, 1.0, 0.3))
    k = cm.n_cohesive
    d = debonding(cm.nodes_um, cm.cohesive_nodes, cm.cohesive_length_um, np.ones(k, bool), 0.0)
    t = math.radians(theta)
    normal = np.array([-math.sin(t), math.cos(t)])
    mid = cm.nodes_um[cm.cohesive_nodes[:, :2]].mean(axis=1)
    offset = np.round(mid @ normal, 6)
    lines, which = np.unique(offset, return_inverse=True)
    per_line = np.bincount(which, weights=cm.cohesive_length_um)
    assert lines.size >= 3 and d.n_runs == lines.size
    # sums of the same lengths in another order: equal to round-off
    assert d.longest_um == pytest.approx(per_line.max(), rel=1e-12)
    assert d.total_um == pytest.approx(cm.cohesive_length_um.sum(), rel=1e-12)
    assert d.depth_um == pytest.approx(-cm.nodes_um[cm.cohesive_nodes.ravel(), 1].min(), rel=1e-12)
