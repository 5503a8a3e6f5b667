"""Debris removal (`damage.fem.remove_debris`, fem/debris.py): which fragments are marked, a
fragment cut loose is removed with its energy booked, and the search leaves a cut that frees
none unchanged."""

import numpy as np
import pytest

from cfrpcut.engine.driver import run
from cfrpcut.fem import step as S
from cfrpcut.fem.debris import connectivity_links, mark_debris
from cfrpcut.fem.method import build_model

from test_fem_cutting import small_case


def strip_of_quads(n_quads):
    """Nodes 0..2n+1 of a 1 × n strip of quads: quad k = (k, k+1, n+2+k, n+1+k)."""
    top = n_quads + 1
    return np.array([[k, k + 1, top + k + 1, top + k] for k in range(n_quads)], np.int64)


def two_bodies():
    """Body A: quads 0–1 (nodes 0–5), node 0 fixed. Body B: quads 2–3 (nodes 6–11), joined to
    A only by one cohesive element (nodes 2, 5 | 6, 9)."""
    qa = strip_of_quads(2)
    quads = np.concatenate([qa, qa + 6])
    coh = np.array([[2, 5, 6, 9]], np.int64)
    n = 12
    fixed = np.zeros((n, 2), np.uint8)
    fixed[0] = 1
    return quads, coh, n, fixed


def marked(quads, coh, n, fixed, *, calive=(1.0,), tie=None, pen=None, f_sc=None, alive=None):
    slaves, masters, weights = tie if tie is not None else (np.zeros(0, np.int64), np.zeros((0, 2), np.int64),
                                                             np.zeros((0, 2)))
    links = connectivity_links(quads, coh, slaves, masters, weights)
    alive = np.ones(quads.shape[0]) if alive is None else np.asarray(alive, float)
    doomed = np.zeros(quads.shape[0], np.bool_)
    count = mark_debris(links, alive, np.asarray(calive, float), fixed,
                        np.zeros(n) if pen is None else pen, np.zeros((n, 2)) if f_sc is None else f_sc, doomed)
    assert count == doomed.sum()
    return doomed


def test_a_body_held_by_a_fixed_node_or_an_intact_link_is_not_debris():
    quads, coh, n, fixed = two_bodies()
    assert not marked(quads, coh, n, fixed).any()                       # joined by the cohesive element
    tie = (np.array([8]), np.array([[2, 5]]), np.array([[0.5, 0.5]]))
    assert not marked(quads, coh, n, fixed, calive=(0.0,), tie=tie).any()  # joined by the tie row
    # a tie row does not join its slave to a master it has no weight on: slave 8 on the edge
    # 2–7 at t = 1 follows node 7 of its own body only
    tie0 = (np.array([8]), np.array([[2, 7]]), np.array([[0.0, 1.0]]))
    assert marked(quads, coh, n, fixed, calive=(0.0,), tie=tie0).tolist() == [False, False, True, True]


def test_a_detached_untouched_body_is_debris_unless_it_touches_something():
    quads, coh, n, fixed = two_bodies()
    assert marked(quads, coh, n, fixed, calive=(0.0,)).tolist() == [False, False, True, True]
    pen = np.zeros(n)
    pen[10] = 1e-9                                                      # touches the tool
    assert not marked(quads, coh, n, fixed, calive=(0.0,), pen=pen).any()
    f_sc = np.zeros((n, 2))
    f_sc[7, 1] = -1.0                                                   # rests on the workpiece
    assert not marked(quads, coh, n, fixed, calive=(0.0,), f_sc=f_sc).any()
    # a deleted quad is not marked again; what is left of its body still is
    assert marked(quads, coh, n, fixed, calive=(0.0,), alive=[1, 1, 0, 1]).tolist() == [False, False, False, True]
    # nothing fixed: everything is debris
    assert marked(quads, coh, n, np.zeros((n, 2), np.uint8)).all()


@pytest.mark.parametrize("mass_factor", [1.0, 4.0])
def test_a_fragment_cut_loose_is_removed_with_its_energy_booked_as_eroded(mass_factor):
    """θ = 0 small cut: a 2 × 2-element patch ahead of the tool is cut loose by deleting the
    ring of elements around it (through the debris path), then thrown at 36 m/s. At the next
    search it is marked and removed: its elements die, its nodes are frozen out of contact,
    and the energy balance does not move — the patch's kinetic and stored energy go to the
    eroded term (a removal that lost them would shift the residual by the patch's kinetic
    energy). With mass scaling the kinetic energy is the inertial masses' (the engine's)."""
    model = build_model(small_case(0.0, remove_debris=True, mass_factor=mass_factor))
    st = model.state
    d = st.method
    run(st, S.run_block, n_steps=1, block_steps=1)
    c = st.x[d["quads"]].mean(axis=1) * 1e6                         # element centroids, µm
    micro = d["phase"] != 2

    def between(values, target):                                    # midway between two rows
        u = np.unique(np.round(values, 6))
        j = np.searchsorted(u, target)
        return 0.5 * (u[j - 1] + u[j])

    xc = between(c[micro, 0], 0.5 * (model.scene.micro_zone.x0 + model.scene.micro_zone.x1))
    yc = between(c[micro, 1], -6.0)
    dist = np.maximum(np.abs(c[:, 0] - xc), np.abs(c[:, 1] - yc))   # rows ≈ 1 µm apart
    patch = micro & (dist < 0.8)
    ring = micro & (dist >= 0.8) & (dist < 1.8)
    assert patch.sum() == 4 and np.all(d["alive"][patch | ring] > 0.0)
    d["doomed"][ring] = True
    d["ist"][S.I_DEBRIS_PENDING] = ring.sum()
    run(st, S.run_block, n_steps=1, block_steps=1)
    assert np.all(d["alive"][ring] == 0.0) and np.all(d["alive"][patch] > 0.0)
    nodes = np.unique(d["quads"][patch])
    st.v[nodes] += np.array([30.0, 20.0])
    run(st, S.run_block, n_steps=100 - st.step % 100, block_steps=1)    # to the next search
    assert st.step % 100 == 0 and d["ist"][S.I_DEBRIS_PENDING] == patch.sum()
    ke = 0.5 * np.sum(st.m[nodes, None] * st.v[nodes] ** 2)
    h0 = st.history_dict()
    run(st, S.run_block, n_steps=10, block_steps=1)                  # removal at the first of them
    h1 = st.history_dict()
    assert np.all(d["alive"][patch] == 0.0) and d["ist"][S.I_DEBRIS] == patch.sum() + ring.sum()
    assert np.all(st.active[nodes] == 0) and np.all(st.v[nodes] == 0.0)
    eroded_jump = h1["eroded_J"][-1] - h0["eroded_J"][-1]
    # the patch flies free (no contact, no other force on it), so its kinetic energy at the
    # removal is the one just measured within its internal vibration, a small part of it
    assert eroded_jump == pytest.approx(ke, rel=0.05)
    # the residual moves by what ten ordinary steps move it (round-off and the trapezoid's
    # O(dt²)), not by the patch's kinetic energy: 1e-3 of it is far above the former, far below
    # a lost kinetic energy
    assert abs(h1["residual_J"][-1] - h0["residual_J"][-1]) < 1e-3 * ke


@pytest.mark.parametrize("theta", [45.0, 135.0])
def test_the_search_in_a_cut_that_frees_no_fragment_changes_nothing(theta):
    """With the option on, a short cut that frees no fragment (so short a cut frees none; the
    removal itself is checked on the patch above) runs the search every 100 steps and must
    leave the run as it was: the same history, bit for bit, as with the option off, so the
    search has no side effect on the state."""
    hists = []
    for remove in (True, False):
        model = build_model(small_case(theta, remove_debris=remove))
        st = model.state
        run(st, S.run_block, t_end=model.t_end)
        assert st.step > 100                      # the search ran
        if remove:
            assert st.method["ist"][S.I_DEBRIS] == 0
        hists.append(st.history_dict())
    on, off = hists
    assert on.keys() == off.keys()
    for k in on:
        assert np.array_equal(on[k], off[k]), k
