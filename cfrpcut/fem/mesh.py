"""Quad meshes of the 2D micro zone whose element edges conform to every fibre–matrix interface.

Frame and units: µm throughout this module (the kernels take metres: ``mesh.nodes_m``);
x along the cut, y = 0 the flat free top surface, +y out of it; the micro zone is the box
0 ≤ x ≤ length (widened a little where the mesher needs it, see below), −depth ≤ y ≤ 0.

Layers (2D plane strain): fibre axis a = (cos θ, sin θ); normal coordinate
s = −x sin θ + y cos θ; fibre where offset + k·P ≤ s ≤ offset + D + k·P (k integer), matrix
elsewhere: the interface lines are s = offset + k·P and s = offset + D + k·P. ``offset`` is
a plain number here; from ``cfrpcut.scene.layout`` (centrelines at s' = layer_offset + k·P,
s' measured from R = (0, −depth_of_cut)) it is offset = layer_offset − D/2 − depth_of_cut·cos θ.

Three meshers, chosen by θ (``micro_zone_mesh`` dispatches):

* θ = 0: rectangles; the rows break at every interface (horizontal lines).
* 30° ≤ θ ≤ 150°: structured parallelograms, one family of lines along the fibres (every
  interface is one of them), the other along x (rows y = const, so top and bottom are
  flat). The ends of the zone are fibre-parallel lines: the zone is a parallelogram whose
  top edge spans 0 ≤ x ≤ length (its bottom edge is shifted by depth·cot θ). θ = 90° gives
  rectangles.
* shallow angles (0 < θ < 30° and 150° < θ < 180°): unstructured quads by gmsh (frontal-
  Delaunay + Blossom recombination) on the box with the interfaces embedded. An interface
  meets the flat top (and bottom) at the angle θ, and any conforming mesh then has an
  element with an angle ≤ θ at that corner; so within ``kink_depth`` of the top and of the
  bottom each interface is bent to meet the boundary at ``kink_angle`` (default 90°). The
  material whose phase this changes (a triangle of area ½ d² (cot θ − cot φ) per crossing)
  is reported in ``mesh.info["kinked_area_um2"]``; the exact phase of the kinked geometry
  is ``mesh.phase_at``. The box ends are moved outward (never inward) where an interface
  would meet the top or bottom within a seed of a corner.

The cutting plane (``cut_plane_y_um``, optional) is a node row of both structured meshers:
the tool's lowest point then travels along element edges, and what is cut off is whole rows.
Without it the plane can run through the middle of a row, and at θ = 0 that halved the 1 µm
force (docs/fem.md "The cutting plane on a node row"). At θ = 0 the row is left out where an
interface lies within half a seed of the plane (no sliver row); the plane is then that close
to the interface's row. ``info["cut_plane_row_distance_um"]`` is the distance from the plane to
the nearest node row (None for the unstructured mesher, which has no rows).

Slivers: a layer boundary closer than half a seed to the top (θ = 0) is snapped onto the top
(the sliver takes the phase beneath; ``info["snapped_area_um2"]``); the bottom is lowered to
keep a seed below the last interface; the parallelogram ends move outward past a nearby interface.

Deterministic: the same arguments give the same arrays (gmsh runs single-threaded).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

MATRIX = 0
FIBRE = 1
EHM = 2

STRUCTURED_MIN_DEG = 30.0


class MeshError(RuntimeError):
    """gmsh could not make a mesh (one line, names the zone and gmsh's reason)."""


def _full_quad(gmsh, what: str, optimize: bool = False):
    """gmsh's full-quad 2D mesh of the current model (frontal-Delaunay for quads, simple
    full-quad recombination, 10 smoothing passes; ``optimize``: 5 Laplace passes after):
    (node tags, coordinates, quad node tags). MeshError naming ``what`` where gmsh fails or
    leaves other elements."""
    for name, value in (("Mesh.Algorithm", 8), ("Mesh.RecombineAll", 1),
                        ("Mesh.RecombinationAlgorithm", 2), ("Mesh.Smoothing", 10)):
        gmsh.option.setNumber(name, value)
    try:
        gmsh.model.mesh.generate(2)
        if optimize:
            gmsh.model.mesh.optimize("Laplace2D", niter=5)
    except Exception as e:
        if type(e) is not Exception:  # gmsh raises bare Exception; anything else is ours
            raise
        raise MeshError(f"gmsh could not mesh {what} ({e})") from None
    tags, coords, _ = gmsh.model.mesh.getNodes()
    et, _e, enodes = gmsh.model.mesh.getElements(2)
    if list(et) != [3]:
        raise MeshError(f"gmsh left non-quad elements (types {list(et)}) in {what}")
    return tags, coords, enodes[0]


def _initialize_gmsh(gmsh) -> None:
    """gmsh.initialize, quiet and on one thread, keeping the process's SIGINT/SIGTERM handlers:
    the Gmsh library installs its own C handler for SIGTERM on initialize (Python still reports
    its own), under which SIGTERM ended the process at once, so a FEM run or campaign worker
    wrote no checkpoint on it (docs/checkpoints.md). The Python handlers are installed again."""
    import signal
    import threading

    keep = {}
    if threading.current_thread() is threading.main_thread():
        keep = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    gmsh.initialize(["-noenv"], readConfigFiles=False, interruptible=False)
    for s, h in keep.items():
        if h is not None:  # None: set outside Python, not ours to restore
            signal.signal(s, h)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.option.setNumber("General.NumThreads", 1)


@dataclass
class QuadMesh:
    """A 2D quad mesh: nodes (n, 2) µm, quads (m, 4) int64 counter-clockwise, phase (m,) int8.

    ``info`` carries the mesher, θ, the layer numbers and what the mesher changed (snapped or
    kinked area, the box actually meshed) and ``interfaces``: the interface polylines
    (list of (k, 2) arrays, µm) inside the zone.
    """

    nodes_um: np.ndarray
    quads: np.ndarray
    phase: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def nodes_m(self) -> np.ndarray:
        return self.nodes_um * 1e-6

    @property
    def n_nodes(self) -> int:
        return int(self.nodes_um.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.quads.shape[0])

    def centroids_um(self) -> np.ndarray:
        return self.nodes_um[self.quads].mean(axis=1)

    def phase_at(self, points_um) -> np.ndarray:
        """Phase (MATRIX/FIBRE) of the layer geometry this mesh was built for, kinks included."""
        p = np.atleast_2d(np.asarray(points_um, dtype=float))
        i = self.info
        ph = layer_phase(p[:, 0], p[:, 1], i["theta_deg"], i["offset_um"], i["fibre_thickness_um"],
                         i["period_um"])
        if i.get("snap_top_below_um") is not None:   # θ = 0 sliver snapped onto the top
            ph = np.where(p[:, 1] > i["snap_top_below_um"], i["snap_top_phase"], ph)
        for tri in i.get("kink_triangles", []):
            inside = _in_triangle(p, np.asarray(tri))
            ph = np.where(inside, 1 - ph, ph)
        return ph.astype(np.int8)

    def node_set(self, name: str) -> np.ndarray:
        """Indices of the nodes on 'top', 'bottom', 'left' or 'right' (the zone's sides)."""
        x, y = self.nodes_um[:, 0], self.nodes_um[:, 1]
        tol = 1e-9
        if name == "top":
            return np.flatnonzero(np.abs(y - self.info["y_top_um"]) < tol)
        if name == "bottom":
            return np.flatnonzero(np.abs(y - self.info["y_bottom_um"]) < tol)
        left, right = self.info["left_line"], self.info["right_line"]
        line = left if name == "left" else right
        if name not in ("left", "right"):
            raise ValueError(f"node set {name!r}: must be top, bottom, left or right")
        # a side is the line through `point` with direction `dir`
        (px, py), (dx, dy) = line
        dist = np.abs((x - px) * dy - (y - py) * dx)
        return np.flatnonzero(dist < 1e-7)


# --- layer geometry ----------------------------------------------------------------------

def normal_coordinate(x, y, theta_deg):
    """s = −x sin θ + y cos θ (µm)."""
    t = math.radians(theta_deg)
    return -np.asarray(x) * math.sin(t) + np.asarray(y) * math.cos(t)


def layer_phase(x, y, theta_deg, offset_um, fibre_thickness_um, period_um):
    """FIBRE where (s − offset) mod P < D, else MATRIX (straight layers, no kinks)."""
    s = normal_coordinate(x, y, theta_deg)
    r = np.mod(s - offset_um, period_um)
    return np.where(r < fibre_thickness_um, FIBRE, MATRIX).astype(np.int8)


def interface_values(s_lo, s_hi, offset_um, fibre_thickness_um, period_um):
    """Sorted interface s-values strictly inside (s_lo, s_hi)."""
    k0 = math.floor((s_lo - offset_um) / period_um) - 1
    k1 = math.ceil((s_hi - offset_um) / period_um) + 1
    vals = []
    for k in range(k0, k1 + 1):
        for v in (offset_um + k * period_um, offset_um + fibre_thickness_um + k * period_um):
            if s_lo < v < s_hi:
                vals.append(v)
    return sorted(vals)


def _in_triangle(p, tri):
    a, b, c = tri
    def cross(o, u, w):
        return (u[0] - o[0]) * (w[:, 1] - o[1]) - (u[1] - o[1]) * (w[:, 0] - o[0])
    d1 = cross(a, b, p)
    d2 = cross(b, c, p)
    d3 = cross(c, a, p)
    neg = (d1 < 0) | (d2 < 0) | (d3 < 0)
    pos = (d1 > 0) | (d2 > 0) | (d3 > 0)
    return ~(neg & pos)


def _subdivide(breaks, target):
    """Points of the intervals between consecutive breaks, each split into round(len/target) ≥ 1."""
    pts = [breaks[0]]
    for a, b in zip(breaks[:-1], breaks[1:]):
        n = max(1, int(round((b - a) / target)))
        pts.extend(a + (b - a) * np.arange(1, n + 1) / n)
    pts[-1] = breaks[-1]
    return np.array(pts, dtype=float)


def _grid_quads(ni, nj):
    """Quads of an (ni+1)×(nj+1) node grid, node (i, j) = j·(ni+1) + i, CCW if i ~ +x, j ~ +y."""
    i, j = np.meshgrid(np.arange(ni), np.arange(nj), indexing="xy")
    n0 = (j * (ni + 1) + i).ravel()
    return np.stack([n0, n0 + 1, n0 + ni + 2, n0 + ni + 1], axis=1).astype(np.int64)


def _base_info(theta_deg, offset_um, D, P, seed_um, kind):
    return dict(theta_deg=float(theta_deg), offset_um=float(offset_um), fibre_thickness_um=float(D),
                period_um=float(P), seed_um=float(seed_um), mesher=kind, snapped_area_um2=0.0,
                kinked_area_um2=0.0, kink_triangles=[], snap_top_below_um=None, y_top_um=0.0,
                cut_plane_row_distance_um=None)


# --- θ = 0: rectangles -------------------------------------------------------------------

def _plane_row_distance(ys, cut_plane_y_um):
    """Distance (µm) from the cutting plane to the nearest of the node rows ys; None without a plane."""
    if cut_plane_y_um is None:
        return None
    return float(np.min(np.abs(np.asarray(ys, dtype=float) - cut_plane_y_um)))


def rectangle_mesh(length_um, depth_um, seed_um, offset_um, fibre_thickness_um, period_um,
                   cut_plane_y_um=None):
    """θ = 0: rows break at every interface y = s and at the cutting plane (unless an interface
    lies within half a seed of it); see the module docstring for slivers."""
    D, P, h = fibre_thickness_um, period_um, seed_um
    info = _base_info(0.0, offset_um, D, P, h, "rectangles")
    ints = interface_values(-depth_um - P, 0.0, offset_um, D, P)
    # top sliver: an interface within h/2 of the top is snapped onto it
    top_ints = [v for v in ints if v > -0.5 * h]
    if top_ints:
        below = min(top_ints)
        info["snap_top_below_um"] = below
        info["snap_top_phase"] = int(layer_phase(0.0, below - 1e-9 * h, 0.0, offset_um, D, P))
        info["snapped_area_um2"] = float(-below * length_um)
        ints = [v for v in ints if v <= -0.5 * h]
    inside = [v for v in ints if v > -depth_um]
    bottom = -depth_um
    if inside and min(inside) < bottom + h:
        bottom = min(inside) - h
    inside = [v for v in ints if v > bottom]
    breaks = [bottom] + inside + [0.0]
    if (cut_plane_y_um is not None and bottom < cut_plane_y_um < 0.0
            and min(abs(b - cut_plane_y_um) for b in breaks) >= 0.5 * h):
        breaks = sorted(breaks + [float(cut_plane_y_um)])
    ys = _subdivide(breaks, h)
    info["cut_plane_row_distance_um"] = _plane_row_distance(ys, cut_plane_y_um)
    nx = max(1, int(round(length_um / h)))
    xs = np.linspace(0.0, length_um, nx + 1)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
    quads = _grid_quads(nx, len(ys) - 1)
    mesh = QuadMesh(nodes, quads, np.zeros(len(quads), np.int8), info)
    info.update(y_bottom_um=float(bottom), left_line=((0.0, 0.0), (0.0, 1.0)),
                right_line=((float(length_um), 0.0), (0.0, 1.0)),
                interfaces=[np.array([[0.0, v], [length_um, v]]) for v in inside],
                box_um=(0.0, float(length_um), float(bottom), 0.0))
    mesh.phase = mesh.phase_at(mesh.centroids_um())
    return mesh


# --- 30° ≤ θ ≤ 150°: structured parallelograms -------------------------------------------

def parallelogram_mesh(theta_deg, length_um, depth_um, seed_um, offset_um, fibre_thickness_um, period_um,
                       cut_plane_y_um=None):
    """Structured mesh: lines s = const (fibre-parallel, every interface among them) × rows y = const.

    Rows are about one seed apart, the cutting plane among them (when given): the rows above
    and below it each divide their height evenly. The s-lines are seed·sin θ apart so the
    edges along x are one seed long (cells: edges h and h/sin θ, angle θ). The zone's top edge spans x ∈ [0, length];
    its ends are the s-lines through (0, 0) and (length, 0), each moved outward (onto an
    interface just outside, or a spacing beyond one just inside) so no end cell is a sliver.
    """
    t = math.radians(theta_deg)
    st, ct = math.sin(t), math.cos(t)
    D, P, h = fibre_thickness_um, period_um, seed_um
    info = _base_info(theta_deg, offset_um, D, P, h, "parallelograms")
    ds = h * st
    s_hi, s_lo = 0.0, -length_um * st           # s decreases with x along the top
    near = interface_values(s_lo - ds, s_hi + ds, offset_um, D, P)
    for v in near:        # no sliver at an end: move the end outward (never inward)
        if s_hi <= v < s_hi + 0.5 * ds:
            s_hi = v                            # onto an interface just outside
        elif s_hi - ds < v < s_hi:
            s_hi = v + ds                       # a full spacing beyond one just inside
    for v in near:
        if s_lo - 0.5 * ds < v <= s_lo:
            s_lo = v
        elif s_lo < v < s_lo + ds:
            s_lo = v - ds
    ints = interface_values(s_lo, s_hi, offset_um, D, P)
    s_vals = _subdivide([s_lo] + ints + [s_hi], ds)[::-1]     # decreasing s = increasing x
    if cut_plane_y_um is not None and -depth_um < cut_plane_y_um < 0.0:
        ys = _subdivide([-depth_um, float(cut_plane_y_um), 0.0], h)
    else:
        ys = np.linspace(-depth_um, 0.0, max(1, int(round(depth_um / h))) + 1)
    ys[-1] = 0.0
    ny = len(ys) - 1
    info["cut_plane_row_distance_um"] = _plane_row_distance(ys, cut_plane_y_um)
    S, Y = np.meshgrid(s_vals, ys, indexing="xy")
    Xn = (Y * ct - S) / st
    nodes = np.stack([Xn.ravel(), Y.ravel()], axis=1)
    quads = _grid_quads(len(s_vals) - 1, ny)
    mesh = QuadMesh(nodes, quads, np.zeros(len(quads), np.int8), info)
    ax = np.array([ct, st])

    def point_on(sv):                         # where s-line sv meets the top
        return (float(-sv / st), 0.0)

    info.update(y_bottom_um=float(-depth_um), left_line=(point_on(s_hi), tuple(ax)),
                right_line=(point_on(s_lo), tuple(ax)),
                interfaces=[np.array([[(-depth_um * ct - v) / st, -depth_um], [-v / st, 0.0]]) for v in ints],
                box_um=(float(min(Xn.min(), 0.0)), float(Xn.max()), float(-depth_um), 0.0))
    mesh.phase = mesh.phase_at(mesh.centroids_um())
    return mesh


# --- shallow angles: unstructured quads with embedded (kinked) interfaces -------------------

def _kinked_polyline(v, theta_deg, y_top, y_bot, d, phi_deg):
    """The interface s = v as a polyline from y_bot to y_top, bent within d of both boundaries.

    Returns (points (4, 2), straight crossings (x_top, x_bot), kink triangles [top, bottom]).
    """
    t = math.radians(theta_deg)
    st, ct = math.sin(t), math.cos(t)
    x_at = lambda y: (y * ct - v) / st        # noqa: E731  the straight line x(y)
    phi = math.radians(phi_deg)
    # the kinked piece keeps the x-direction of travel of the straight line (sign of cot θ)
    sgn = 1.0 if ct >= 0 else -1.0
    cot_phi = sgn * (math.cos(phi) / math.sin(phi))
    xk_top = x_at(y_top - d)
    xk_bot = x_at(y_bot + d)
    top_new = xk_top + d * cot_phi
    bot_new = xk_bot - d * cot_phi
    pts = np.array([[bot_new, y_bot], [xk_bot, y_bot + d], [xk_top, y_top - d], [top_new, y_top]])
    tri_top = [(xk_top, y_top - d), (top_new, y_top), (x_at(y_top), y_top)]
    tri_bot = [(xk_bot, y_bot + d), (bot_new, y_bot), (x_at(y_bot), y_bot)]
    return pts, (x_at(y_top), x_at(y_bot)), [tri_top, tri_bot]


def unstructured_mesh(theta_deg, length_um, depth_um, seed_um, offset_um, fibre_thickness_um, period_um,
                      kink_depth_um=None, kink_angle_deg=90.0):
    """gmsh quads on the box with the (kinked) interfaces embedded; for 0 < θ < 30°, 150° < θ < 180°."""
    try:
        import gmsh
    except ImportError as exc:  # pragma: no cover - gmsh is a dependency of the fem extra
        raise ImportError("the shallow-angle mesher needs gmsh: pip install 'cfrpcut[fem]'") from exc
    t = math.radians(theta_deg)
    st, ct = math.sin(t), math.cos(t)
    D, P, h = fibre_thickness_um, period_um, seed_um
    d = h if kink_depth_um is None else float(kink_depth_um)
    info = _base_info(theta_deg, offset_um, D, P, h, "unstructured-gmsh")
    y_top, y_bot = 0.0, -float(depth_um)
    cot_abs = abs(ct / st)
    x_l, x_r = 0.0, float(length_um)
    # all interfaces that can meet the box (with some room for moved ends)
    room = length_um + depth_um * cot_abs + 4 * d * cot_abs + 10 * h
    s_corners = [normal_coordinate(x, y, theta_deg) for x in (-room, length_um + room) for y in (y_top, y_bot)]
    vals = interface_values(min(s_corners), max(s_corners), offset_um, D, P)
    lines = [(v, *_kinked_polyline(v, theta_deg, y_top, y_bot, d, kink_angle_deg)) for v in vals]
    # move the ends outward until no kink structure (plus a seed) straddles a side
    for _ in range(50):
        moved = False
        for v, pts, _cross, _tris in lines:
            for lo, hi in ((min(pts[2, 0], pts[3, 0], _cross[0]), max(pts[2, 0], pts[3, 0], _cross[0])),
                           (min(pts[0, 0], pts[1, 0], _cross[1]), max(pts[0, 0], pts[1, 0], _cross[1]))):
                lo -= 2 * h
                hi += 2 * h
                if lo < x_l < hi:
                    x_l = lo
                    moved = True
                if lo < x_r < hi:
                    x_r = hi
                    moved = True
        if not moved:
            break
    # keep the interfaces that cross the box
    kept = []
    for v, pts, cross, tris in lines:
        xs_all = np.concatenate([pts[:, 0], cross])
        if xs_all.max() <= x_l or xs_all.min() >= x_r:
            continue
        kept.append((v, pts, tris))
    _initialize_gmsh(gmsh)
    try:
        gmsh.model.add("micro")
        occ = gmsh.model.occ
        rect = occ.addRectangle(x_l, y_bot, 0.0, x_r - x_l, y_top - y_bot)
        curves = []
        for v, pts, _tris in kept:
            # extend the outer pieces beyond the box so the fragment cuts cleanly at the sides
            p = pts.copy()
            tags = [occ.addPoint(float(a), float(b), 0.0) for a, b in p]
            for a, b in zip(tags[:-1], tags[1:]):
                curves.append(occ.addLine(a, b))
        occ.synchronize()
        out, _ = occ.fragment([(2, rect)], [(1, c) for c in curves])
        occ.synchronize()
        # pieces of interfaces beyond the sides stay as free curves: only quads are read
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        tags, coords, quad_tags = _full_quad(gmsh, f"the micro zone at θ = {theta_deg}", optimize=True)
    finally:
        gmsh.finalize()
    coords = coords.reshape(-1, 3)[:, :2]
    order = np.argsort(tags, kind="stable")
    tags = tags[order]
    coords = coords[order]
    index = {int(tg): i for i, tg in enumerate(tags)}
    conn = np.array([index[int(n)] for n in quad_tags], dtype=np.int64).reshape(-1, 4)
    used = np.unique(conn)
    remap = -np.ones(len(coords), dtype=np.int64)
    remap[used] = np.arange(len(used))
    nodes = coords[used].astype(float)
    conn = remap[conn]
    # snap the flat boundaries exactly (gmsh roundoff ~1e-15)
    for val, col in ((y_top, 1), (y_bot, 1), (x_l, 0), (x_r, 0)):
        nodes[np.abs(nodes[:, col] - val) < 1e-9 * h, col] = val
    # counter-clockwise corners
    p = nodes[conn]
    area = 0.5 * ((p[:, 2, 0] - p[:, 0, 0]) * (p[:, 3, 1] - p[:, 1, 1])
                  - (p[:, 3, 0] - p[:, 1, 0]) * (p[:, 2, 1] - p[:, 0, 1]))
    conn[area < 0] = conn[area < 0][:, ::-1]
    tris, area_k, polylines = [], 0.0, []
    for v, pts, ktris in kept:
        polylines.append(_clip_polyline_x(pts, x_l, x_r))
        for tri in ktris:
            tri = np.asarray(tri)
            if tri[:, 0].min() >= x_l and tri[:, 0].max() <= x_r:
                tris.append(tri.tolist())
                a = 0.5 * abs((tri[1, 0] - tri[0, 0]) * (tri[2, 1] - tri[0, 1])
                              - (tri[2, 0] - tri[0, 0]) * (tri[1, 1] - tri[0, 1]))
                area_k += a
    info.update(y_bottom_um=y_bot, kink_triangles=tris, kinked_area_um2=float(area_k),
                kink_depth_um=d, kink_angle_deg=float(kink_angle_deg),
                left_line=((x_l, 0.0), (0.0, 1.0)), right_line=((x_r, 0.0), (0.0, 1.0)),
                interfaces=[pl for pl in polylines if len(pl) >= 2], box_um=(x_l, x_r, y_bot, y_top))
    mesh = QuadMesh(nodes, conn, np.zeros(len(conn), np.int8), info)
    mesh.phase = mesh.phase_at(mesh.centroids_um())
    return mesh


def _clip_polyline_x(pts, x_l, x_r):
    """The part of a polyline (monotone in y) with x_l ≤ x ≤ x_r."""
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        ta, tb = 0.0, 1.0
        dx = b[0] - a[0]
        if abs(dx) > 0:
            t1, t2 = (x_l - a[0]) / dx, (x_r - a[0]) / dx
            ta, tb = max(ta, min(t1, t2)), min(tb, max(t1, t2))
        elif not (x_l <= a[0] <= x_r):
            continue
        if tb <= ta:
            continue
        pa, pb = a + ta * (b - a), a + tb * (b - a)
        if not out:
            out.append(pa)
        elif np.hypot(*(out[-1] - pa)) > 1e-12:
            out.append(pa)
        out.append(pb)
    return np.array(out)


def micro_zone_mesh(theta_deg, length_um, depth_um, seed_um=1.0, offset_um=0.0,
                    fibre_thickness_um=7.5, period_um=12.5, cut_plane_y_um=None, **kwargs) -> QuadMesh:
    """The fibre-conforming micro-zone mesh for any θ in [0, 180) (see the module docstring).
    cut_plane_y_um: the cutting plane, a node row of the structured meshers.

    >>> m = micro_zone_mesh(90.0, 25.0, 10.0)
    >>> m.info["mesher"], m.n_elements > 0
    ('parallelograms', True)
    """
    th = float(theta_deg) % 180.0
    if not (length_um > 0 and depth_um > 0 and seed_um > 0):
        raise ValueError(f"length_um = {length_um}, depth_um = {depth_um}, seed_um = {seed_um}: must be > 0")
    if not 0.0 < fibre_thickness_um < period_um:
        raise ValueError(f"fibre_thickness_um = {fibre_thickness_um}: must be in (0, period_um = {period_um})")
    if th == 0.0:
        return rectangle_mesh(length_um, depth_um, seed_um, offset_um, fibre_thickness_um, period_um,
                              cut_plane_y_um)
    if STRUCTURED_MIN_DEG <= th <= 180.0 - STRUCTURED_MIN_DEG:
        return parallelogram_mesh(th, length_um, depth_um, seed_um, offset_um, fibre_thickness_um, period_um,
                                  cut_plane_y_um)
    return unstructured_mesh(th, length_um, depth_um, seed_um, offset_um, fibre_thickness_um, period_um, **kwargs)


# --- EHM zone below the micro zone, and the tied two-zone workpiece -------------------------

def ehm_zone_mesh(x_left_um, x_right_um, y_top_um, depth_um, top_size_um=2.0, max_size_um=10.0,
                  grading=0.3, top_nodes_x_um=None) -> QuadMesh:
    """Graded quads (gmsh, full-quad recombination) of the EHM box below the micro zone.

    Element size top_size at the top face, growing by ``grading`` µm per µm of depth up to
    max_size. With ``top_nodes_x_um`` (sorted, from x_left to x_right) the top face has these
    nodes and the midpoint of each pair (the full-quad recombination splits every edge in
    two). Phase EHM. Deterministic.
    """
    import gmsh
    if not (x_right_um > x_left_um and depth_um > 0):
        raise ValueError(f"EHM box x = [{x_left_um}, {x_right_um}], depth {depth_um}: must be non-empty")
    y0 = float(y_top_um)
    yb = y0 - float(depth_um)
    if top_nodes_x_um is None:
        n_top = max(1, int(round((x_right_um - x_left_um) / top_size_um)))
        top_nodes_x_um = np.linspace(x_left_um, x_right_um, n_top + 1)
    xt = np.asarray(top_nodes_x_um, dtype=float)
    _initialize_gmsh(gmsh)
    try:
        gmsh.model.add("ehm")
        geo = gmsh.model.geo
        top_pts = [geo.addPoint(float(x), y0, 0.0) for x in xt[::-1]]      # right to left
        pbl = geo.addPoint(float(xt[0]), yb, 0.0)
        pbr = geo.addPoint(float(xt[-1]), yb, 0.0)
        top_lines = [geo.addLine(a, b) for a, b in zip(top_pts[:-1], top_pts[1:])]
        left = geo.addLine(top_pts[-1], pbl)
        bottom = geo.addLine(pbl, pbr)
        right = geo.addLine(pbr, top_pts[0])
        loop = geo.addCurveLoop(top_lines + [left, bottom, right])
        geo.addPlaneSurface([loop])
        geo.synchronize()
        for c in top_lines:
            gmsh.model.mesh.setTransfiniteCurve(c, 3)   # full-quad: 2 edges per curve
        f = gmsh.model.mesh.field.add("MathEval")
        gmsh.model.mesh.field.setString(
            f, "F", f"Min({max_size_um}, {top_size_um} + {grading}*({y0} - y))")
        gmsh.model.mesh.field.setAsBackgroundMesh(f)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        tags, coords, quad_tags = _full_quad(gmsh, "the EHM zone")
    finally:
        gmsh.finalize()
    nodes, conn = _compact(tags, coords, quad_tags)
    for val, col in ((y0, 1), (yb, 1), (xt[0], 0), (xt[-1], 0)):
        nodes[np.abs(nodes[:, col] - val) < 1e-9 * top_size_um, col] = val
    conn = _ccw(nodes, conn)
    info = dict(mesher="ehm-gmsh", y_top_um=y0, y_bottom_um=yb, box_um=(float(xt[0]), float(xt[-1]), yb, y0),
                top_size_um=top_size_um, max_size_um=max_size_um, interfaces=[],
                left_line=((float(xt[0]), 0.0), (0.0, 1.0)), right_line=((float(xt[-1]), 0.0), (0.0, 1.0)))
    return QuadMesh(nodes, conn, np.full(len(conn), EHM, np.int8), info)


def quality_areas(mesh):
    p = mesh.nodes_um[mesh.quads]
    return 0.5 * ((p[:, 2, 0] - p[:, 0, 0]) * (p[:, 3, 1] - p[:, 1, 1])
                  - (p[:, 3, 0] - p[:, 1, 0]) * (p[:, 2, 1] - p[:, 0, 1]))


def _compact(tags, coords, enodes):
    coords = coords.reshape(-1, 3)[:, :2]
    order = np.argsort(tags, kind="stable")
    tags, coords = tags[order], coords[order]
    pos = np.searchsorted(tags, enodes).astype(np.int64)
    conn = pos.reshape(-1, 4)
    used = np.unique(conn)
    remap = -np.ones(len(coords), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return coords[used].astype(float), remap[conn]


def _ccw(nodes, conn):
    p = nodes[conn]
    area = 0.5 * ((p[:, 2, 0] - p[:, 0, 0]) * (p[:, 3, 1] - p[:, 1, 1])
                  - (p[:, 3, 0] - p[:, 1, 0]) * (p[:, 2, 1] - p[:, 0, 1]))
    conn = conn.copy()
    conn[area < 0] = conn[area < 0][:, ::-1]
    return conn


def boundary_edges_on_line(mesh, y_um, tol=1e-9):
    """Boundary edges (k, 2) of ``mesh`` lying on the horizontal line y = y_um, sorted by x."""
    from cfrpcut.fem.quality import edge_adjacency
    edges, elems, _ = edge_adjacency(mesh.quads)
    bnd = edges[elems[:, 1] < 0]
    y = mesh.nodes_um[:, 1]
    on = (np.abs(y[bnd[:, 0]] - y_um) < tol) & (np.abs(y[bnd[:, 1]] - y_um) < tol)
    e = bnd[on]
    return e[np.argsort(mesh.nodes_um[e, 0].mean(axis=1), kind="stable")]


@dataclass
class TwoZoneMesh:
    """Micro zone on top of an EHM zone, one node numbering, joined by a tie (fem.tie)."""

    mesh: QuadMesh            # all elements; phase MATRIX/FIBRE in the micro zone, EHM below
    n_micro_nodes: int        # nodes [0, n_micro_nodes) belong to the micro zone
    n_micro_elements: int
    tie: object               # fem.tie.Tie: slaves = micro-zone bottom nodes, masters = EHM top face


def two_zone_mesh(micro: QuadMesh, ehm_depth_um, top_size_um=None, max_size_um=10.0, grading=0.3) -> TwoZoneMesh:
    """Put an EHM zone under ``micro`` (spanning its bottom edge) and tie the micro bottom to it.

    The micro zone is the fine (slave) side; the EHM top face, whose nodes are every k-th
    micro-bottom node (k ≈ top_size_um / seed, default 2 seeds), is the master. The two zones
    keep separate nodes on the tie line.
    """
    from cfrpcut.fem.tie import build_tie
    yb = micro.info["y_bottom_um"]
    bottom = micro.node_set("bottom")
    xb = micro.nodes_um[bottom, 0]
    h = micro.info.get("seed_um", 1.0)
    top = 2.0 * h if top_size_um is None else float(top_size_um)
    # nested tie: every master-face node sits on a slave node, so the transferred slave
    # forces are consistent and an affine field is exact. gmsh's full-quad step halves each
    # top edge, so the top points are every 2k-th slave node (k ≈ top size / seed) and the
    # midpoints gmsh adds are then moved along the face onto the slave node nearest them.
    xs = np.sort(xb)
    k = max(1, int(round(top / max(float(np.median(np.diff(xs))), 1e-12))))
    pick = list(range(0, len(xs), 2 * k))
    if pick[-1] != len(xs) - 1:
        if len(xs) - 1 - pick[-1] < k and len(pick) > 1:
            pick[-1] = len(xs) - 1
        else:
            pick.append(len(xs) - 1)
    ehm = ehm_zone_mesh(float(xs[0]), float(xs[-1]), yb, ehm_depth_um, top_size_um=top,
                        max_size_um=max_size_um, grading=grading, top_nodes_x_um=xs[pick])
    on_top = np.flatnonzero(ehm.nodes_um[:, 1] == yb)
    near = np.abs(ehm.nodes_um[on_top, 0][:, None] - xs[None, :]).argmin(axis=1)
    ehm.nodes_um[on_top, 0] = xs[near]
    if len(np.unique(near)) != len(near) or np.any(quality_areas(ehm) <= 0):
        raise MeshError("the EHM top face could not be nested in the micro-zone bottom: use a coarser top_size_um")
    n0 = micro.n_nodes
    nodes = np.concatenate([micro.nodes_um, ehm.nodes_um])
    quads = np.concatenate([micro.quads, ehm.quads + n0])
    phase = np.concatenate([micro.phase, ehm.phase])
    info = dict(micro.info)
    info.update(y_bottom_um=ehm.info["y_bottom_um"], ehm=ehm.info)
    both = QuadMesh(nodes, quads, phase, info)
    master_edges = boundary_edges_on_line(ehm, yb) + n0
    tie = build_tie(nodes, np.sort(bottom), master_edges)
    return TwoZoneMesh(both, n0, micro.n_elements, tie)


def _micro_boundary_chains(micro: QuadMesh):
    """Node chains (µm-sorted) of the micro zone's bottom, left and right sides."""
    x = micro.nodes_um
    bottom = micro.node_set("bottom")
    bottom = bottom[np.argsort(x[bottom, 0], kind="stable")]
    left = micro.node_set("left")
    left = left[np.argsort(-x[left, 1], kind="stable")]          # top to bottom
    right = micro.node_set("right")
    right = right[np.argsort(x[right, 1], kind="stable")]        # bottom to top
    return bottom, left, right


def _pick_every(chain, nodes, target):
    """Every 2k-th node of a chain (ends kept), k ≈ target / spacing (see two_zone_mesh)."""
    p = nodes[chain]
    step = float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(chain) > 1 else target
    k = max(1, int(round(target / max(step, 1e-12))))
    pick = list(range(0, len(chain), 2 * k))
    if pick[-1] != len(chain) - 1:
        if len(chain) - 1 - pick[-1] < k and len(pick) > 1:
            pick[-1] = len(chain) - 1
        else:
            pick.append(len(chain) - 1)
    return chain[pick]


def _straighten_sides(micro: QuadMesh, lean_below_um: float) -> QuadMesh:
    """``micro`` with each fibre-parallel side that leans by less than ``lean_below_um`` over
    the zone's depth (θ near 90°) made vertical, through its outermost node.

    Such a side would leave a sliver triangle of EHM at the workpiece end, thinner than one
    EHM element (gmsh cannot give its short edge the two segments full-quad needs, and its
    elements would set the time step). Each node moves along x by the side's offset at its
    height, d(y), times max(0, 1 − distance inside the side / (2·lean_below_um)): the end
    cells widen by at most d, the next ones by less, so cell widths change by at most half
    (d < lean_below_um) and no cell inverts. Interfaces inside stay where they were except
    within that blend band of the end, whose cells keep their phase. A choice of this
    implementation.
    """
    x = micro.nodes_um.copy()
    info = dict(micro.info)
    _, left, right = _micro_boundary_chains(micro)
    band = 2.0 * lean_below_um
    for chain, name, outward in ((left, "left_line", -1.0), (right, "right_line", 1.0)):
        xs = micro.nodes_um[chain, 0]
        lean = float(xs.max() - xs.min())
        if not 1e-9 < lean < lean_below_um:
            continue
        (px, py), (dx, dy) = info[name]
        x_side = px + (x[:, 1] - py) * dx / dy          # the side's x at each node's height
        x_end = float(xs.max() if outward > 0 else xs.min())
        inside = outward * (x_side - x[:, 0])             # ≥ 0 inside the zone
        x[:, 0] += (x_end - x_side) * np.clip(1.0 - inside / band, 0.0, 1.0)
        x[chain, 0] = x_end                               # exactly vertical
        info[name] = ((x_end, 0.0), (0.0, 1.0))
        info.setdefault("straightened_sides", []).append(name.split("_")[0])
    if "straightened_sides" not in info:
        return micro
    return QuadMesh(x, micro.quads, micro.phase, info)


def workpiece_mesh(micro: QuadMesh, ehm_depth_um, top_size_um=None, max_size_um=10.0,
                   grading=0.3) -> TwoZoneMesh:
    """The micro zone inside a rectangular workpiece of EHM, tied along every micro boundary but the top.

    The rectangle spans the micro zone's x-extent and reaches ``ehm_depth_um`` below its
    bottom; the EHM fills what the micro zone does not (below it, and for a parallelogram
    zone the two triangles at its ends, one of which reaches the top surface), so the
    workpiece has vertical ends for every θ. The EHM is meshed by gmsh (full-quad), sized
    ``top_size_um`` (default 2 seeds) along the tie and growing by ``grading`` µm per µm of
    distance up to ``max_size_um``. The tie is nested as in ``two_zone_mesh``. A side that
    leans by less than one EHM element (θ near 90°) is first made vertical
    (``_straighten_sides``; ``info["straightened_sides"]``) and is then an end of the
    workpiece, not tied. gmsh's failures are raised as MeshError.
    """
    import gmsh
    from cfrpcut.fem.tie import build_tie
    h = micro.info.get("seed_um", 1.0)
    top = 2.0 * h if top_size_um is None else float(top_size_um)
    micro = _straighten_sides(micro, top)
    xm = micro.nodes_um
    X0, X1 = float(xm[:, 0].min()), float(xm[:, 0].max())
    yb = float(micro.info["y_bottom_um"])
    ybot = yb - float(ehm_depth_um)
    bottom, left, right = _micro_boundary_chains(micro)
    tol = 1e-9 * h
    left_tied = xm[left, 0].max() - xm[left, 0].min() > tol       # an inclined side
    right_tied = xm[right, 0].max() - xm[right, 0].min() > tol
    # EHM surfaces (counter-clockwise point loops): the box below the micro zone and, for an
    # inclined side, the triangle between it and the vertical end; they share the pieces of
    # y = yb outside the micro bottom. Interface points: every 2k-th slave node.
    bp = [tuple(xm[i]) for i in _pick_every(bottom, xm, top)]             # left to right
    x_bl, x_br = bp[0][0], bp[-1][0]
    box = [(X0, ybot), (X1, ybot), (X1, yb)]
    if x_br < X1 - tol:
        box.append((x_br, yb))
    box += bp[::-1][1:-1] if x_br < X1 - tol else bp[::-1][:-1]
    if x_bl > X0 + tol:
        box += [(x_bl, yb), (X0, yb)]
    elif box[-1] != (X0, yb):
        box.append((X0, yb))
    loops = [box]
    clean = list(bp)
    if right_tied:
        rp = [tuple(xm[i]) for i in _pick_every(right, xm, top)]          # bottom to top
        tri = ([(x_br, yb), (X1, yb)] if x_br < X1 - tol else [(x_br, yb)])
        tri += [(X1, 0.0)] if rp[-1][0] < X1 - tol else []
        tri += rp[::-1][:-1]                                             # top to bottom, no (x_br, yb)
        loops.append(tri)
        clean += rp
    if left_tied:
        lp = [tuple(xm[i]) for i in _pick_every(left, xm, top)]           # top to bottom
        tri = [(X0, yb)] if x_bl > X0 + tol else []
        tri += lp[::-1]                                                  # bottom to top
        if lp[0][0] > X0 + tol:
            tri.append((X0, 0.0))
        loops.append(tri)
        clean += lp
    key = lambda p: (round(p[0] / tol), round(p[1] / tol))  # noqa: E731
    iface_set = {key(p) for p in clean}
    _initialize_gmsh(gmsh)
    try:
        gmsh.model.add("workpiece")
        geo = gmsh.model.geo
        point_tags, line_tags, tied_lines = {}, {}, []

        def point(p):
            k = key(p)
            if k not in point_tags:
                point_tags[k] = geo.addPoint(float(p[0]), float(p[1]), 0.0)
            return point_tags[k]

        for loop in loops:
            ring = []
            for q in loop:                                    # drop repeated points
                if not ring or key(q) != key(ring[-1]):
                    ring.append(q)
            if key(ring[0]) == key(ring[-1]):
                ring.pop()
            curves = []
            for i in range(len(ring)):
                pa, pb = ring[i], ring[(i + 1) % len(ring)]
                ta, tb = point(pa), point(pb)
                if (tb, ta) in line_tags:
                    curves.append(-line_tags[(tb, ta)])
                    continue
                ln = geo.addLine(ta, tb)
                line_tags[(ta, tb)] = ln
                curves.append(ln)
                if key(pa) in iface_set and key(pb) in iface_set:
                    tied_lines.append(ln)
            geo.addPlaneSurface([geo.addCurveLoop(curves)])
        geo.synchronize()
        for c in tied_lines:
            gmsh.model.mesh.setTransfiniteCurve(c, 3)     # full-quad: 2 edges per curve
        fd = gmsh.model.mesh.field.add("Distance")
        gmsh.model.mesh.field.setNumbers(fd, "CurvesList", tied_lines)
        gmsh.model.mesh.field.setNumber(fd, "Sampling", 50)
        ft = gmsh.model.mesh.field.add("MathEval")
        gmsh.model.mesh.field.setString(ft, "F", f"Min({max_size_um}, {top} + {grading}*F{fd})")
        gmsh.model.mesh.field.setAsBackgroundMesh(ft)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        tags, coords, quad_tags = _full_quad(gmsh, "the EHM workpiece")
    finally:
        gmsh.finalize()
    enodes_xy, conn = _compact(tags, coords, quad_tags)
    for val, col in ((0.0, 1), (ybot, 1), (X0, 0), (X1, 0)):
        enodes_xy[np.abs(enodes_xy[:, col] - val) < 1e-9 * top, col] = val
    conn = _ccw(enodes_xy, conn)
    ehm = QuadMesh(enodes_xy, conn, np.full(len(conn), EHM, np.int8), {})
    # nest: EHM nodes on the tie move onto the nearest slave node
    slaves = np.unique(np.concatenate([bottom] + ([left] if left_tied else []) + ([right] if right_tied else [])))
    sp = xm[slaves]
    from cfrpcut.fem.quality import edge_adjacency
    edges, elems, _ = edge_adjacency(conn)
    bnd = edges[elems[:, 1] < 0]
    on_iface = np.zeros(len(enodes_xy), dtype=bool)
    chains = [bp] + ([rp] if right_tied else []) + ([lp] if left_tied else [])
    seg = [(np.asarray(c[i]), np.asarray(c[i + 1])) for c in chains for i in range(len(c) - 1)]
    for nid in np.unique(bnd):
        p = enodes_xy[nid]
        for a, b in seg:
            ab = b - a
            t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
            if np.linalg.norm(a + t * ab - p) < 1e-6 * h:
                on_iface[nid] = True
                break
    ids = np.flatnonzero(on_iface)
    near = np.argmin(np.linalg.norm(enodes_xy[ids][:, None, :] - sp[None, :, :], axis=2), axis=1)
    enodes_xy[ids] = sp[near]
    if len(np.unique(near)) != len(near) or np.any(quality_areas(ehm) <= 0):
        raise MeshError("the EHM tie face could not be nested in the micro-zone boundary: use a coarser top_size_um")
    n0 = micro.n_nodes
    nodes = np.concatenate([xm, enodes_xy])
    quads = np.concatenate([micro.quads, conn + n0])
    phase = np.concatenate([micro.phase, ehm.phase])
    info = dict(micro.info)
    info.update(y_bottom_um=ybot, box_um=(X0, X1, ybot, 0.0), left_line=((X0, 0.0), (0.0, 1.0)),
                right_line=((X1, 0.0), (0.0, 1.0)),
                ehm=dict(mesher="ehm-gmsh", top_size_um=top, max_size_um=max_size_um, grading=grading))
    both = QuadMesh(nodes, quads, phase, info)
    on_e = on_iface[bnd[:, 0]] & on_iface[bnd[:, 1]]
    master_edges = bnd[on_e] + n0
    tie = build_tie(nodes, slaves, master_edges)
    return TwoZoneMesh(both, n0, micro.n_elements, tie)
