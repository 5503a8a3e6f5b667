"""SPH debris removal (`damage.sph.remove_debris`, sph/debris.py): which particles go, that
they leave the neighbour lists, and that a removal closes the energy balance."""

import numpy as np
import pytest

from cfrpcut.scene.tool import tool_geometry
from cfrpcut.sph import api
from cfrpcut.sph import step as S
from cfrpcut.sph.debris import remove_debris
from cfrpcut.sph.neighbours import build_verlet, build_verlet_within

DX = 1e-6
H = 1.3 * DX          # the shipped smoothing length; support 2h = 2.6 spacings


def two_blocks(gap_spacings):
    """A 6 × 6 block at the origin and a 4 × 4 block to its right, `gap_spacings` between
    their nearest particle columns."""
    a = api.lattice(6, 6, DX)
    b = api.lattice(4, 4, DX) + np.array([(5 + gap_spacings) * DX, DX])
    return np.concatenate([a, b]), np.arange(52) >= 36


def removal(x, *, fixed=None, tool_xy=(1.0, 1.0), v=None):
    n = x.shape[0]
    start, nbr = build_verlet(x, 2 * H + 0.3 * DX)
    bc = np.zeros((n, 2), np.uint8)
    if fixed is not None:
        bc[fixed] = 1
    v = np.ones((n, 2)) if v is None else v.copy()
    active = np.ones(n, np.uint8)
    removed = np.zeros(n, np.bool_)
    geom = tool_geometry(5e-6, 25.0, 10.0, 20e-6, 20e-6)
    count, ke = remove_debris(x, v, np.full(n, 2.0), bc, active, start, nbr, removed, 2 * H, geom,
                              tool_xy[0], tool_xy[1], 2 * H)
    assert count == removed.sum()
    assert np.all(v[removed] == 0.0) and np.all(active[removed] == 0) and np.all(active[~removed] == 1)
    return removed, ke


def test_a_block_beyond_the_kernel_support_and_far_from_the_tool_is_removed():
    x, b = two_blocks(3.0)                                # 3 spacings > 2h: no interaction
    removed, ke = removal(x, fixed=np.arange(6))          # the bottom row of block a fixed
    assert np.array_equal(removed, b)
    assert ke == pytest.approx(0.5 * 2.0 * 2.0 * b.sum())  # ½ m |v|², m = 2, |v|² = 2
    # within the support (2 spacings < 2h) it is part of the workpiece
    x2, _ = two_blocks(2.0)
    assert not removal(x2, fixed=np.arange(6))[0].any()
    # nothing fixed: both blocks go
    assert removal(x)[0].all()


def test_a_detached_block_near_the_tool_stays():
    x, b = two_blocks(3.0)
    # the tool's lowest point one spacing above block b's top row: within 2h of it
    top_b = x[b, 1].max()
    removed, _ = removal(x, fixed=np.arange(6), tool_xy=(x[b, 0].mean(), top_b + DX))
    assert not removed.any()


def test_removed_particles_are_in_no_neighbour_list():
    x, b = two_blocks(1.0)                                # within reach of each other
    start, nbr = build_verlet_within(x, 2 * H, ~b)
    s_all, n_all = build_verlet(x, 2 * H)
    assert np.all(np.diff(start)[b] == 0)
    assert not np.isin(nbr, np.nonzero(b)[0]).any()
    # the others keep exactly their pairs among themselves
    for i in np.nonzero(~b)[0]:
        mine = n_all[s_all[i]:s_all[i + 1]]
        assert np.array_equal(nbr[start[i]:start[i + 1]], mine[~b[mine]])


def test_a_fragment_in_flight_is_removed_in_the_run_with_its_kinetic_energy_booked():
    """A fixed matrix block and a free one 3 spacings away moving off at (20, 10) m/s, no tool:
    at the first search (step 100) the free block is removed — at rest, out of contact, out of
    the lists — and the balance does not move: its kinetic energy goes to the eroded term."""
    x, b = two_blocks(3.0)
    v0 = np.zeros_like(x)
    v0[b] = (20.0, 10.0)
    scene = api.SphScene(x, DX, phase=api.MATRIX, params=api.SphParams(spacing_m=DX), v0=v0)
    scene.fix(x[:, 1] < DX)
    sim = scene.build()
    st = sim.state
    d = st.method
    d["prm"][S.P_DEBRIS] = 1.0
    sim.run(n_steps=S.DEBRIS_EVERY_STEPS - 1)
    ke_b = 0.5 * np.sum(st.m[b, None] * st.v[b] ** 2)
    assert not d["removed"].any() and ke_b > 0.0
    h0 = st.history_dict()
    sim.run(n_steps=11)
    h1 = st.history_dict()
    assert np.array_equal(d["removed"], b) and d["ist"][S.I_DEBRIS] == b.sum()
    assert np.all(st.v[b] == 0.0) and np.all(st.active[b] == 0)
    nb = d["nbr"][:d["start"][-1]]
    assert not np.isin(nb, np.nonzero(b)[0]).any()        # the forced rebuild left them out
    # the free block moved ballistically (no force reaches it), so its kinetic energy at
    # step 100 is the one at step 99 to round-off
    assert h1["eroded_J"][-1] - h0["eroded_J"][-1] == pytest.approx(ke_b, rel=1e-9)
    assert h1["kinetic_J"][-1] < 1e-3 * ke_b
    # the residual moves by what ordinary steps move it, not by the block's kinetic energy
    assert abs(h1["residual_J"][-1] - h0["residual_J"][-1]) < 1e-6 * ke_b
