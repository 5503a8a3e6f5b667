"""Neighbour search: cell lists with counting sort and Verlet lists with a skin vs brute force."""

import numpy as np
import pytest
from sph_support import lattice

from cfrpcut.sph.neighbours import VerletList, build_verlet, cell_sort

DX = 1e-6
H = 1.3 * DX


def brute_pairs(x, r):
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    i, j = np.nonzero(d2 < r * r)
    keep = i != j
    return set(zip(i[keep].tolist(), j[keep].tolist()))


def list_pairs(start, nbr):
    return {(i, int(j)) for i in range(start.size - 1) for j in nbr[start[i]:start[i + 1]]}


def test_cell_sort_is_a_stable_permutation():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 30 * DX, (500, 2))
    order, cs, ncx, ncy, x0, y0, cell = cell_sort(x, 2.9 * DX)
    assert np.array_equal(np.sort(order), np.arange(500))
    for c in range(ncx * ncy):
        members = order[cs[c]:cs[c + 1]]
        assert np.all(np.diff(members) > 0)  # stable: ascending index inside a cell
        ix = ((x[members, 0] - x0) / cell).astype(int)
        iy = ((x[members, 1] - y0) / cell).astype(int)
        assert np.all(np.minimum(iy, ncy - 1) * ncx + np.minimum(ix, ncx - 1) == c)


@pytest.mark.parametrize("skin", [0.0, 0.3 * DX])
def test_verlet_equals_brute_force_after_random_displacements(skin):
    rng = np.random.default_rng(2)
    x = lattice(30, 20, DX) + 0.2 * DX * rng.uniform(-1, 1, (600, 2))
    vl = VerletList(H, skin)
    assert vl.update(x)
    assert list_pairs(vl.start, vl.nbr) == brute_pairs(x, 2 * H + skin)
    # symmetric lists: j ∈ N(i) ⇔ i ∈ N(j) (what makes the pair forces antisymmetric)
    pairs = list_pairs(vl.start, vl.nbr)
    assert all((j, i) in pairs for i, j in pairs)
    for _ in range(20):
        # random moves of up to 0.15 spacing per particle and call
        x = x + 0.15 * DX * rng.uniform(-1, 1, x.shape) / np.sqrt(2)
        rebuilt = vl.update(x)
        held = list_pairs(vl.start, vl.nbr)
        inside = brute_pairs(x, 2 * H)
        # whatever the schedule, every pair within the kernel support is in the list
        assert inside <= held
        if rebuilt:
            assert held == brute_pairs(x, 2 * H + skin)
        else:
            # kept only while nobody moved skin/2 since the build
            assert np.abs(x - vl.x_ref).max() < 0.5 * skin
    if skin == 0.0:
        assert vl.builds == 21
    else:
        assert 1 < vl.builds < 21


def test_far_particle_does_not_blow_up_the_grid():
    x = np.vstack([lattice(10, 10, DX), [[1.0, 1.0]]])  # one particle a metre away
    order, cs, ncx, ncy, x0, y0, cell = cell_sort(x, 2.9 * DX)
    assert ncx * ncy <= 4 * len(x) + 1024
    st, nb = build_verlet(x, 2.9 * DX)
    assert list_pairs(st, nb) == brute_pairs(x, 2.9 * DX)


def test_jitted_maintenance_matches_the_class():
    from cfrpcut.sph.neighbours import verlet_maintain

    rng = np.random.default_rng(4)
    x = lattice(20, 15, DX)
    vl = VerletList(H, 0.3 * DX)
    vl.update(x)
    x_ref = x.copy()
    st, nb = vl.start.copy(), vl.nbr.copy()
    for _ in range(10):
        x = x + 0.05 * DX * rng.uniform(-1, 1, x.shape)
        r1 = vl.update(x)
        st, nb, r2 = verlet_maintain(x, x_ref, st, nb, vl.r_list, vl.skin)
        assert r1 == r2
        assert np.array_equal(st, vl.start) and np.array_equal(nb, vl.nbr)
        assert np.array_equal(x_ref, vl.x_ref)


def test_non_finite_particle_neither_hangs_nor_corrupts():
    # a NaN or inf position (the health check stops the run later) must not hang the grid
    # sizing or index out of range; it gets no neighbours, the others are unaffected
    x = lattice(12, 12, DX)
    good = brute_pairs(x, 2.9 * DX)
    xb = np.vstack([x, [[np.nan, 0.0], [np.inf, 1e-6], [-np.inf, np.nan]]])
    st, nb = build_verlet(xb, 2.9 * DX)
    assert list_pairs(st, nb) == good
