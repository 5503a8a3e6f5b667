"""Workpiece self-contact of the FEM (fem/self_contact.py, docs/fem.md "Self-contact").

The kernel on hand-made configurations (force along the edge normal, reactions that balance it
with no moment, nothing for a node outside, on its own element, beyond the depth limit, or on
an edge held by a live cohesive element), and the whole step on two elastic matrix blocks
thrown at each other: with self-contact they bounce (momentum kept to round-off, the energy
balance closed, the penetration within the penalty's estimate), without it they pass through
each other.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from cfrpcut.config import validate_case
from cfrpcut.engine.driver import run
from cfrpcut.engine.state import EngineConfig, make_state
from cfrpcut.fem import step as S
from cfrpcut.fem.cohesive_mesh import split_interfaces
from cfrpcut.fem.mesh import EHM, FIBRE, MATRIX, QuadMesh
from cfrpcut.fem.method import method_arrays
from cfrpcut.fem.self_contact import B_BUILDS, candidate_edges, contact_state, exposed_edges, self_contact_forces
from cfrpcut.fem.tie import build_tie
from cfrpcut.materials import props as P
from cfrpcut.materials.props import matrix_props, props_from_config
from cfrpcut.scene.tool import tool_geometry

UM = 1e-6
SKIN = 0.5 * UM    # the candidate lists' margin (method.SELF_CONTACT_SKIN_SEEDS at a 1 µm seed)


def _grid(x0, y0, nx, ny, first=0):
    xs = x0 + np.arange(nx + 1, dtype=float)
    ys = y0 + np.arange(ny + 1, dtype=float)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    n0 = (j * (nx + 1) + i).ravel() + first
    return nodes, np.stack([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1], axis=1).astype(np.int64)


# ---------------------------------------------------------------- the kernel on one edge
def _one_edge_scene(node_xy):
    """A unit square element (nodes 0–3, µm) and a needle element (nodes 4–7) standing 5 µm
    tall on its lowest node 4 at node_xy, so that only node 4 can be inside the square."""
    x, y = node_xy
    nodes = np.array([[0, 0], [1, 0], [1, 1], [0, 1],
                      [x, y], [x + 0.05, y + 5.0], [x, y + 5.1], [x - 0.05, y + 5.0]], float)
    quads = np.array([[0, 1, 2, 3], [4, 5, 6, 7]], np.int64)
    return nodes * UM, quads


def _kernel(nodes, quads, alive=None, cnodes=np.zeros((0, 4), np.int64),
            cbulk=np.zeros((0, 2), np.int64), calive=np.zeros(0), gmax=0.5 * UM, before=None):
    """The kernel at `nodes` (unit masses and step); `before`: positions of a first call (the
    pair's birth, which sets its offset g0)."""
    from cfrpcut.fem.quad import node_element_incidence
    phase = np.full(quads.shape[0], MATRIX)
    e, o, a, b = candidate_edges(quads, phase, (MATRIX, FIBRE), cnodes, cbulk, np.zeros(0, np.int64))
    n = nodes.shape[0]
    ptr, inc, _ = node_element_incidence(quads, n)
    m = np.ones(n)
    fsc = np.zeros((n, 2))
    alive = np.ones(quads.shape[0]) if alive is None else alive
    state = tuple(contact_state(n, o.shape[0]).values())
    out = None
    for x in ([before] if before is not None else []) + [nodes]:
        out = self_contact_forces(x, m, m, 1.0, 0.4, gmax, SKIN, 2 * UM, e, o, a, b, quads, ptr, inc,
                                  alive, calive, *state, fsc)
    return (out[0], out[1], out[2], out[4]), fsc


def test_node_inside_an_edge_gets_the_penalty_force_along_its_normal():
    # node 4 found 0.02 µm inside the square's top edge (the pair's birth: no force, offset
    # g0 = −0.02 µm), then at (0.3, 0.9) µm: 0.1 µm inside, ξ = 0.7 along 3→2 (the nearest
    # edge: the left one is 0.3 µm away) — the force acts on g − g0 = −0.08 µm
    nodes, quads = _one_edge_scene([0.3, 0.9])
    born, _ = _one_edge_scene([0.3, 0.98])
    (pairs0, stored0, _, _), f0 = _kernel(born, quads)
    assert pairs0 == 0 and stored0 == 0.0 and not f0.any()
    (pairs, stored, deepest, ne), fsc = _kernel(nodes, quads, before=born)
    k = 0.4 * 1.0 / 1.0 ** 2                    # c m_min / dt², unit masses and step
    g = -0.08 * UM
    assert pairs == 1 and ne == 8
    assert deepest == pytest.approx(0.1 * UM, rel=1e-12)
    assert stored == pytest.approx(0.5 * k * g * g, rel=1e-9)
    applied = -fsc                              # internal-force sign
    assert applied[4] == pytest.approx([0.0, -k * g], rel=1e-9, abs=1e-20)   # pushed up, out of the square
    assert applied[3] == pytest.approx([0.0, k * g * 0.7], rel=1e-9, abs=1e-20)  # 1 − ξ at x = 0 (node 3)
    assert applied[2] == pytest.approx([0.0, k * g * 0.3], rel=1e-9, abs=1e-20)  # ξ at x = 1 (node 2)
    assert np.abs(applied.sum(axis=0)).max() < 1e-12 * k * abs(g)          # no net force
    moment = np.sum(nodes[:, 0] * applied[:, 1] - nodes[:, 1] * applied[:, 0])
    assert abs(moment) < 1e-12 * k * abs(g) * UM    # and no moment (round-off of k|g|·1 µm)
    # backing out to 0.05 µm inside: the offset is still −0.02 µm, the force k·0.03 µm
    back, _ = _one_edge_scene([0.3, 0.95])
    (pairs, stored, deepest, ne), fsc = _kernel(back, quads, before=born)
    assert -fsc[4, 1] == pytest.approx(k * 0.03 * UM, rel=1e-9)


def test_the_force_is_the_gradient_of_the_penalty_energy():
    # a tilted, distorted square (so the edge's normal turns when its nodes move) and the needle
    # node 0.08 µm beyond its offset: the applied forces must be −∂(½ k (g − g0)²)/∂x for every
    # node coordinate, central differences of the returned stored energy (step 1e-6 µm: the
    # energy is quadratic in g, so the differences are exact to round-off, ~1e-7 relative)
    from cfrpcut.fem.quad import node_element_incidence
    c, s_ = np.cos(0.35), np.sin(0.35)
    sq = np.array([[0.0, 0.0], [1.1, 0.05], [1.0, 0.95], [-0.05, 1.0]]) @ np.array([[c, s_], [-s_, c]])
    top = 0.7 * sq[2] + 0.3 * sq[3]                         # ξ = 0.3 along 2→3 of the top edge
    nrm = np.array([sq[3, 1] - sq[2, 1], sq[2, 0] - sq[3, 0]])
    nrm /= np.linalg.norm(nrm)                               # outward (up) normal of 2→3
    def scene(depth):
        tip = top - depth * nrm
        needle = [tip, tip + [0.05, 5.0], tip + [0.0, 5.1], tip + [-0.05, 5.0]]
        return np.vstack([sq, needle]) * UM
    quads = np.array([[0, 1, 2, 3], [4, 5, 6, 7]], np.int64)
    e, o, a, b = candidate_edges(quads, np.full(2, MATRIX), (MATRIX, FIBRE), np.zeros((0, 4), np.int64),
                                 np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
    ptr, inc, _ = node_element_incidence(quads, 8)
    m = np.linspace(1.0, 1.7, 8)

    def call(x, state):
        f = np.zeros((8, 2))
        out = self_contact_forces(x, m, m, 1.0, 0.4, 0.5 * UM, SKIN, 2 * UM, e, o, a, b, quads, ptr,
                                  inc, np.ones(2), np.zeros(0), *state, f)
        return out, f

    state = tuple(contact_state(8, o.shape[0]).values())
    call(scene(0.02), state)                                 # birth: offset −0.02 µm
    x = scene(0.1)
    (pairs, stored, *_), f = call(x, tuple(a_.copy() for a_ in state))
    assert pairs == 1 and stored > 0.0
    h = 1e-12
    for i in (2, 3, 4):
        for d in range(2):
            xp, xm = x.copy(), x.copy()
            xp[i, d] += h
            xm[i, d] -= h
            ep = call(xp, tuple(a_.copy() for a_ in state))[0][1]
            em = call(xm, tuple(a_.copy() for a_ in state))[0][1]
            grad = (ep - em) / (2 * h)
            assert -f[i, d] == pytest.approx(-grad, rel=1e-5, abs=1e-9 * abs(f).max())


def test_a_node_found_inside_is_not_kicked_out():
    # a node first seen 0.3 µm in (an edge just exposed by a deletion): no force at its birth,
    # and none while it backs out
    deep, quads = _one_edge_scene([0.3, 0.7])
    out, _ = _one_edge_scene([0.3, 0.8])
    (pairs, stored, deepest, ne), fsc = _kernel(out, quads, before=deep)
    assert deepest == pytest.approx(0.2 * UM, rel=1e-9)
    assert pairs == 0 and not fsc.any()


@pytest.mark.parametrize("xy, gmax_um", [([0.3, 1.05], 0.5), ([1.2, 0.9], 0.5), ([0.5, 0.4], 0.35)])
def test_no_force_outside_beside_or_too_deep(xy, gmax_um):
    # above the edge (g > 0), beside it (ξ > 1, and outside the right edge), 0.4–0.6 µm from
    # every edge with a depth limit of 0.35 µm (inside from another side)
    # (the node moved 0.05 µm down since the call before: a pair born then would push now)
    nodes, quads = _one_edge_scene(xy)
    before, _ = _one_edge_scene([xy[0], xy[1] + 0.05])
    (pairs, stored, deepest, ne), fsc = _kernel(nodes, quads, gmax=gmax_um * UM, before=before)
    assert pairs == 0 and stored == 0.0 and not fsc.any()


def test_own_element_and_a_bonded_interface_are_not_contact():
    # two squares side by side sharing no nodes (a split interface x = 1), the left square's
    # node 1 moved 0.1 µm into the right one (which puts the right square's node 4 inside the
    # left one too): two contacts pushing them apart while the cohesive element is dead, none
    # while it lives
    left, ql = _grid(0.0, 0.0, 1, 1)
    right, qr = _grid(1.0, 0.0, 1, 1, first=4)
    nodes = np.vstack([left, right]) * UM
    quads = np.vstack([ql, qr])
    born = nodes.copy()
    born[1, 0] += 0.01 * UM                      # left square's lower right corner, into the right one
    nodes[1, 0] += 0.1 * UM
    cn = np.array([[1, 3, 4, 6]], np.int64)     # left edge 1–3 bonded to right edge 4–6
    cb = np.array([[0, 1]], np.int64)
    (pairs_bonded, *_), f_b = _kernel(nodes, quads, cnodes=cn, cbulk=cb, calive=np.ones(1), before=born)
    (pairs_open, *_), f_o = _kernel(nodes, quads, cnodes=cn, cbulk=cb, calive=np.zeros(1), before=born)
    assert pairs_bonded == 0 and not f_b.any()
    assert pairs_open == 2 and -f_o[1, 0] < 0.0 < -f_o[4, 0]      # pushed apart
    e, o, a, b = candidate_edges(quads, np.full(2, MATRIX), (MATRIX, FIBRE), cn, cb, np.zeros(0, np.int64))
    ex = np.zeros(o.shape[0], np.int64)
    assert exposed_edges(o, a, b, np.ones(2), np.ones(1), ex) == 6      # the bonded pair is not
    assert exposed_edges(o, a, b, np.ones(2), np.zeros(1), ex) == 8


def test_shared_edges_are_exposed_only_once_their_neighbour_is_gone():
    nodes, quads = _grid(0.0, 0.0, 2, 1)
    e, o, a, b = candidate_edges(quads, np.full(2, MATRIX), (MATRIX, FIBRE), np.zeros((0, 4), np.int64),
                                 np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
    ex = np.zeros(o.shape[0], np.int64)
    assert exposed_edges(o, a, b, np.ones(2), np.zeros(0), ex) == 6      # the outline
    assert exposed_edges(o, a, b, np.array([1.0, 0.0]), np.zeros(0), ex) == 4   # element 0 alone
    assert (o[ex[:4]] == 0).all()
    # tie slaves take every edge with one out: nodes 0 and 3 (the left edge x = 0) as slaves
    # remove that edge and the two it meets at them
    e2, o2, a2, b2 = candidate_edges(quads, np.full(2, MATRIX), (MATRIX, FIBRE), np.zeros((0, 4), np.int64),
                                     np.zeros((0, 2), np.int64), np.array([0, 3]))
    assert e2.shape[0] == e.shape[0] - 3


# ---------------------------------------------------------------- two blocks thrown together
V0 = 10.0          # m/s each, toward each other
GAP_UM = 0.5


def _blocks_model(self_contact: bool):
    case = validate_case({"version": 1, "name": "selfcontact", "dimension": 2,
                          "cut": {"depth_um": 4.0, "length_um": 3.0},
                          "workpiece": {"fibre_orientation_deg": 0.0},
                          "method": {"kind": "fem", "seed_um": 1.0}})
    a, qa = _grid(0.0, 0.0, 8, 8)
    b, qb = _grid(8.0 + GAP_UM, 0.0, 8, 8, first=a.shape[0])
    qm = QuadMesh(np.vstack([a, b]), np.vstack([qa, qb]), np.full(128, MATRIX, np.int8), {})
    cm = split_interfaces(qm)
    tie = build_tie(cm.nodes_um, np.zeros(0, np.int64), np.zeros((0, 2), np.int64))
    mat = case.materials
    props = props_from_config(mat, case.damage.sph, mode="fem", fibre_angle_deg=0.0,
                              element_length_m=UM)
    # elastic: yield 1e5 MPa (the contact stress ρ c v ≈ 28 MPa would reach the real 74.7 MPa
    # nowhere, but the test is about contact, not plasticity)
    props["matrix"] = matrix_props(E_GPa=mat.matrix.E_GPa, nu=mat.matrix.nu, yield_MPa=1e5,
                                   mode="fem", hardening=[(0.0, 1e5), (1.0, 1.1e5)])
    dens = {MATRIX: mat.matrix.density_kg_per_m3, FIBRE: mat.fibre.density_kg_per_m3,
            EHM: mat.ehm.density_kg_per_m3}
    shear = {MATRIX: float(props["matrix"][P.MAT_G]), FIBRE: 1.0, EHM: 1.0}
    hg, bv = case.method.hourglass, case.method.bulk_viscosity
    data, mass = method_arrays(cm, SimpleNamespace(tie=tie), props, dens, shear,
                               kappa_s=hg.coefficient, kappa_v=0.0, bulk_q1=bv.linear,
                               bulk_q2=bv.quadratic, self_contact=self_contact)
    x = cm.nodes_um * UM
    v = np.zeros_like(x)
    left = x[:, 0] < 8.25 * UM
    v[left, 0] = V0
    v[~left, 0] = -V0
    cfg = EngineConfig(mass_scale=1.0, cutting_speed_m_per_s=1e-9, ramp_travel_m=0.0,
                       safety=float(case.method.cfl), pen_limit_m=1.0, v_limit_m_per_s=1e4,
                       history_every=5, health_every=1000)
    geom = tool_geometry(2e-6, 5.0, 6.0, 20e-6, 20e-6)
    st = make_state(x, mass, geom, np.array([0.0, 1e-3]), cfg, offset=np.zeros(x.shape[0]),
                    v=v, method=data)
    return st, mass, left


def _throw(self_contact: bool, n_steps=700, skin_um=None):
    st, mass, left = _blocks_model(self_contact)
    if skin_um is not None:
        st.method["prm"][S.P_SC_SKIN] = skin_um * UM
    p0 = float(np.sum(mass[left] * st.v[left, 0]))        # momentum of one block
    ke0 = 0.5 * float(np.sum(mass[:, None] * st.v ** 2))
    deepest = 0.0
    for _ in range(n_steps // 50):
        run(st, S.run_block, n_steps=50)
        deepest = max(deepest, float(st.method["wacc"][S.W_SC_DEEPEST]))
    return st, mass, left, p0, ke0, deepest


def test_two_elastic_blocks_bounce_off_each_other():
    """Closing at 2 V0 over a 0.5 µm gap, the blocks touch after ≈ 25 ns and, as 1D bars would,
    stay in contact ≈ 2L/c_L = 2 · 8 µm / 2.4 km/s ≈ 7 ns; 700 steps (≈ 110 ns) see them apart."""
    st, mass, left, p0, ke0, deepest = _throw(True)
    h = st.history_dict()
    # each block now moves away from the other. Square plane-strain blocks are not 1D bars
    # (which would swap their momenta exactly): their Poisson expansion at impact leaves a part
    # of the energy in vibration (measured: mean velocity −0.87 V0, the kinetic energy 0.90 of
    # the initial one; −0.82 … −0.87 V0 for penalty factors 0.4 … 0.1); bound −0.75 V0
    # (without self-contact it stays +V0)
    p_left = float(np.sum(mass[left] * st.v[left, 0]))
    assert p_left < -0.75 * p0
    # momentum of the pair: the pair forces are equal and opposite (kernel test), so only
    # round-off may change it: 1e-12 of one block's momentum
    p_tot = float(np.sum(mass * st.v[:, 0]))
    assert abs(p_tot) < 1e-12 * abs(p0)
    # the balance closes: the residual (which includes the self-contact work) within 1e-2 of the
    # initial KE. The trapezoid work of velocity Verlet is exact up to dt²/8 Σ|f|²/m (docs/sph.md
    # "Energies"); for the contact springs at ω·dt ≈ √(2c) ≈ 0.6 that is ≈ (ω dt)²/8 ≈ 5 % of
    # their peak energy, itself < 0.25 KE0 here: ≤ 1.2e-2 KE0 (measured 1.9e-3)
    assert abs(h["residual_J"][-1]) < 1e-2 * ke0
    # and the contact gave back what it took: its work over a bounce is the penalty's
    # non-conservation (the stiffness follows dt, the nearest edge switches, the clamped ξ),
    # < 2 % of KE0 (measured −1.1 %; −27 % before the inside test, pairs picked up deep; −5.8 %
    # at the tool's penalty factor 0.4, where the faces rattle open and shut within a step)
    assert abs(h["self_contact_J"][-1]) < 0.02 * ke0
    # penetration: bars meeting at ±V0 carry the contact stress ρ c_L V0; a face node
    # (tributary length ℓ, m = ½ρℓ², in two pairs: its own and its opposite's) enters by
    # ρ c_L V0 ℓ / (2 k), k = c_p m/dt², i.e. V0 dt (c_L dt/ℓ)/c_p ≈ 14 nm here; a suddenly
    # applied load overshoots its static value by at most 2× (measured 15 nm)
    dt = float(np.median(h["dt_s"][1:]))
    c_l = float(st.method["c_el"][0])          # the matrix P-wave speed (uniaxial strain)
    estimate = V0 * dt * (c_l * dt / UM) / float(st.method["prm"][S.P_SC_PEN_C])
    assert 0.0 < deepest < 2.0 * estimate


def test_without_self_contact_they_pass_through_each_other():
    st, mass, left, p0, ke0, deepest = _throw(False)
    assert deepest == 0.0
    # no force between them: each block keeps its momentum
    assert float(np.sum(mass[left] * st.v[left, 0])) == pytest.approx(p0, rel=1e-9)
    assert np.max(st.x[left, 0]) > 8.5 * UM + 0.5 * UM           # inside the other block


def test_candidate_lists_give_the_same_contact_for_any_skin():
    """The lists are a superset of every valid pair while no exposed node has moved a third of
    the skin, and each is in edge order, so the contact must not depend on the skin: a skin of
    1e-4 µm (lists rebuilt every step), the shipped 0.5 µm and 30 µm (every exposed edge on
    every node's list, more entries than the lists' capacity: the brute-force search, rebuilt
    every step) give bit-identical bounces."""
    runs = {s_um: _throw(True, skin_um=s_um)[0] for s_um in (1e-4, 0.5, 30.0)}
    ref = runs[30.0]
    for s_um, st in runs.items():
        np.testing.assert_array_equal(st.x, ref.x)
        np.testing.assert_array_equal(st.history_dict()["self_contact_J"],
                                      ref.history_dict()["self_contact_J"])
    builds = {s_um: int(st.method["sc_book"][B_BUILDS]) for s_um, st in runs.items()}
    # 700 steps: every step at the thin skin and the brute force (over capacity); at 0.5 µm the
    # fastest face node (≲ 2 V0 in the impact) moves 0.17 µm in ≳ 50 steps
    assert builds[1e-4] == builds[30.0] == 700
    assert builds[0.5] <= 700 // 50
