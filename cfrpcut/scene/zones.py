"""The scene: workpiece box, micro zone / EHM zone, the fibre layout and the tool's path.

Frame and units as scene/layout.py (µm; x = 0 at the workpiece end where the tool enters,
tool travelling +x; y = 0 at the top free surface; nominal cutting plane y = −depth).
docs/scene.md describes every box and margin; `Scene.to_arrays()` is what goes under
`/scene` in the HDF5 result (docs/results-format.md).

Along x:
- the tool's lowest point starts where the tool is exactly `start_gap` (Euclidean distance,
  measured with the tool's signed distance) clear of the workpiece: for a positive rake this
  is x_start = −start_gap − r, the fillet's foremost point being r ahead of the lowest point;
- the cut length is the tool's travel from first contact (the position where that
  clearance is 0; x = −r for a positive rake) to its final position x_end = x_contact + L;
- the workpiece ends where its far face is `ahead` clear of the tool at its final position
  (x1 = x_end + r + ahead for a positive rake).
Along y: micro zone from the top down to `micro_zone_depth` below the cutting plane, EHM zone
below it, `ehm_depth` thick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cfrpcut.scene import rules
from cfrpcut.scene.layout import FibreLayout
from cfrpcut.scene.tool import ToolProfile, tool_sdf, tool_sdf_many

MICRO = 0
EHM = 1
OUTSIDE = -1

# Arc resolution of the tool outline used to estimate how far the tool reaches ahead (the
# lower bracket of the clearance search, which then uses the exact signed distance).
_ARC_POINTS_FOR_EXTENT = 2000

# Sampling of the micro zone for its own fibre fraction (reported, not a rule): a quarter of
# the resolution, capped at half a million samples (3D scenes take a coarser step; the fraction is only reported).
_FRACTION_SAMPLES_MAX = 500_000


@dataclass(frozen=True)
class Box:
    """Axis-aligned rectangle in the x–y plane, µm."""

    x0: float
    x1: float
    y0: float
    y1: float

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        return self.y1 - self.y0

    def contains(self, points) -> np.ndarray:
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        return (p[:, 0] >= self.x0) & (p[:, 0] <= self.x1) & (p[:, 1] >= self.y0) & (p[:, 1] <= self.y1)

    def as_array(self) -> np.ndarray:
        return np.array([self.x0, self.x1, self.y0, self.y1], dtype=np.float64)


def tool_front_um(tool: ToolProfile, height_um: float) -> float:
    """How far (µm) the tool reaches in +x ahead of its lowest point, over the heights
    0 ≤ y − y_lowest ≤ height_um (the part of the tool that can meet the workpiece).

    From the outline with a dense arc: the chord polygon lies inside the true arc, so this
    is a lower bound, short by less than r(1 − cos(Δ/2)) < 1e-6 r.
    """
    poly = tool.outline(n_arc=_ARC_POINTS_FOR_EXTENT)[:-1]
    return float(_clip_below(poly, height_um)[:, 0].max())


def _min_phi_on_segment(geom: np.ndarray, a, b, samples: int = 201, iters: int = 50) -> float:
    """min over the segment a–b of φ of the tool `geom` (lowest point at the origin).

    The distance from a convex set is convex along a line (outside the set): the best of
    `samples` evenly spaced points brackets the minimum, a golden-section search refines it.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.linspace(0.0, 1.0, samples)
    pts = a[None, :] + t[:, None] * (b - a)[None, :]
    phi = tool_sdf_many(pts, 0.0, 0.0, geom)[0]
    k = int(np.argmin(phi))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, samples - 1)]

    ax, ay, dx, dy = float(a[0]), float(a[1]), float(b[0] - a[0]), float(b[1] - a[1])

    def f(u):
        return tool_sdf(ax + u * dx, ay + u * dy, 0.0, 0.0, geom)[0]

    g = (math.sqrt(5.0) - 1.0) / 2.0
    t1, t2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(t1), f(t2)
    for _ in range(iters):
        if f1 <= f2:
            hi, t2, f2 = t2, t1, f1
            t1 = hi - g * (hi - lo)
            f1 = f(t1)
        else:
            lo, t1, f1 = t1, t2, f2
            t2 = lo + g * (hi - lo)
            f2 = f(t2)
    return float(min(phi[k], f1, f2))


def clearance_offset_um(tool: ToolProfile, y_lo: float, y_hi: float, clearance: float,
                        top_length: float = 0.0) -> float:
    """How far ahead of the tool's lowest point (at the origin) a vertical face spanning
    heights y_lo..y_hi must stand to be exactly `clearance` µm (Euclidean) from the tool.

    With top_length > 0 the face has a horizontal top edge (the workpiece's free surface)
    running top_length ahead from its upper end, which a forward-leaning (negative-rake)
    tool can approach above the workpiece. Bisection: the distance grows monotonically as
    the face moves ahead, from 0 at the tool's reach.
    """
    front = tool_front_um(tool, y_hi)
    geom = tool.geom

    def dist(dx):
        d = _min_phi_on_segment(geom, (dx, y_lo), (dx, y_hi))
        if top_length > 0.0:
            d = min(d, _min_phi_on_segment(geom, (dx, y_hi), (dx + top_length, y_hi)))
        return d

    lo = front - 1e-9  # the outline's reach is a lower bound: the face there touches or cuts the tool
    step = clearance + 1e-3 * tool.edge_radius + 1e-9
    hi = front + step
    while dist(hi) < clearance:  # an inclined face can need more than `clearance` of offset
        lo, hi = hi, hi + step
    for _ in range(48):  # the bracket is <= clearance + reach wide: 2^-48 of it is < 1e-12 µm
        mid = 0.5 * (lo + hi)
        if dist(mid) < clearance:
            lo = mid
        else:
            hi = mid
    return hi


def _clip_below(poly: np.ndarray, h: float) -> np.ndarray:
    """Vertices of the closed polygon (m, 2) clipped to the half-plane y ≤ h (vertices
    below h, plus the crossings of the edges with y = h)."""
    q = np.roll(poly, -1, axis=0)
    below = poly[poly[:, 1] <= h]
    cross = (poly[:, 1] <= h) != (q[:, 1] <= h)
    p0, p1 = poly[cross], q[cross]
    t = (h - p0[:, 1]) / (p1[:, 1] - p0[:, 1])
    return np.vstack([below, p0 + t[:, None] * (p1 - p0)])


@dataclass(frozen=True)
class Scene:
    """Everything geometric about one case, in µm (see the module docstring)."""

    dimension: int
    layout: FibreLayout
    tool: ToolProfile
    depth_um: float
    cut_length_um: float
    start_gap_um: float
    ramp_um: float
    speed_mm_per_min: float
    micro_zone_depth_um: float
    ahead_um: float
    ehm_depth_um: float
    ehm_element_size_um: float
    method: str
    resolution_um: float
    workpiece: Box
    micro_zone: Box
    ehm_zone: Box
    tool_start_um: tuple[float, float]
    tool_end_um: tuple[float, float]
    tool_front_um: float
    tool_contact_x_um: float
    micro_fibre_fraction: float = field(default=float("nan"))

    # --- construction ---------------------------------------------------------------
    @classmethod
    def build(
        cls,
        *,
        dimension: int,
        theta_deg: float,
        fibre_diameter_um: float,
        volume_fraction: float,
        layer_offset_um: float,
        depth_um: float,
        cut_length_um: float,
        start_gap_um: float,
        micro_zone_depth_um: float,
        ahead_um: float,
        ehm_depth_um: float,
        edge_radius_um: float,
        rake_deg: float,
        clearance_deg: float,
        rake_face_length_um: float,
        flank_face_length_um: float,
        resolution_um: float,
        method: str = "sph",
        ehm_element_size_um: float = 10.0,
        ramp_um: float = 0.0,
        speed_mm_per_min: float = 500.0,
    ) -> "Scene":
        """Build and check a scene from plain numbers; raises ValueError naming the fields."""
        res_field = "method.spacing_um" if method == "sph" else "method.seed_um"
        errors = []
        if not depth_um > 0.0:
            errors.append(f"cut.depth_um = {depth_um:g}: the tool cannot reach the workpiece (must be > 0)")
        if not cut_length_um > 0.0:
            errors.append(f"cut.length_um = {cut_length_um:g}: must be > 0")
        if not start_gap_um >= 0.0:
            errors.append(f"cut.start_gap_um = {start_gap_um:g}: must be >= 0")
        if not resolution_um > 0.0:
            errors.append(f"{res_field} = {resolution_um:g}: must be > 0")
        if not ehm_depth_um > 0.0:
            errors.append(f"workpiece.ehm_depth_um = {ehm_depth_um:g}: must be > 0")
        # The tool must never touch the EHM (DESIGN.md): at least two spacings/seeds of
        # resolved material between the tool's lowest point and the EHM zone.
        if not micro_zone_depth_um >= 2.0 * resolution_um:
            errors.append(
                f"workpiece.micro_zone_depth_um = {micro_zone_depth_um:g} with cut.depth_um = {depth_um:g}: "
                f"the tool's lowest point would be within {micro_zone_depth_um:g} µm of the EHM zone; "
                f"the micro zone must reach at least two {res_field} (= {2.0 * resolution_um:g} µm) "
                f"below the cutting plane"
            )
        if errors:
            raise ValueError("; ".join(errors))

        layout = FibreLayout(
            dimension=dimension, theta_deg=theta_deg, fibre_diameter_um=fibre_diameter_um,
            volume_fraction=volume_fraction, depth_um=depth_um, layer_offset_um=layer_offset_um,
        )
        errors = layout.resolution_errors(resolution_um, res_field)
        tool = ToolProfile(edge_radius_um, rake_deg, clearance_deg, rake_face_length_um, flank_face_length_um)
        rake_top = edge_radius_um * (1.0 + math.sin(math.radians(rake_deg))) + rake_face_length_um * math.cos(
            math.radians(rake_deg)
        )
        if rake_top <= depth_um:
            errors.append(
                f"tool.rake_face_length_um = {rake_face_length_um:g}: the rake face ends {rake_top:.3g} µm above "
                f"the edge, below the top of the workpiece (cut.depth_um = {depth_um:g})"
            )
        if errors:
            raise ValueError("; ".join(errors))

        front = tool_front_um(tool, depth_um)
        y_cut = -depth_um
        y_micro = y_cut - micro_zone_depth_um
        y_bottom = y_micro - ehm_depth_um
        # heights of the workpiece relative to the tool's lowest point
        band = (y_bottom - y_cut, 0.0 - y_cut)
        # start: every point of the tool start_gap (Euclidean) clear of the workpiece's
        # entry face and its top surface
        x_start = -clearance_offset_um(tool, *band, start_gap_um, top_length=cut_length_um)
        # first contact: where that clearance is 0; the cut length is the travel from there
        x_contact = -clearance_offset_um(tool, *band, 0.0, top_length=cut_length_um)
        x_end = x_contact + cut_length_um
        # end: the workpiece's far face `ahead` clear of the tool at its final position
        x1 = x_end + clearance_offset_um(tool, *band, ahead_um)
        workpiece = Box(0.0, x1, y_bottom, 0.0)
        micro = Box(0.0, x1, y_micro, 0.0)
        ehm = Box(0.0, x1, y_bottom, y_micro)
        scene = cls(
            dimension=dimension, layout=layout, tool=tool, depth_um=depth_um, cut_length_um=cut_length_um,
            start_gap_um=start_gap_um, ramp_um=ramp_um, speed_mm_per_min=speed_mm_per_min,
            micro_zone_depth_um=micro_zone_depth_um, ahead_um=ahead_um, ehm_depth_um=ehm_depth_um,
            ehm_element_size_um=ehm_element_size_um, method=method, resolution_um=resolution_um,
            workpiece=workpiece, micro_zone=micro, ehm_zone=ehm,
            tool_start_um=(x_start, y_cut), tool_end_um=(x_end, y_cut), tool_front_um=front,
            tool_contact_x_um=x_contact,
        )
        object.__setattr__(scene, "micro_fibre_fraction", scene._sample_micro_fraction())
        return scene

    @classmethod
    def from_case(cls, case) -> "Scene":
        wp, tool, cut, m = case.workpiece, case.tool, case.cut, case.method
        kind = m.kind
        resolution = float(m.spacing_um if kind == "sph" else m.seed_um)
        return cls.build(
            dimension=int(case.dimension),
            theta_deg=float(wp.fibre_orientation_deg),
            fibre_diameter_um=float(wp.fibre_diameter_um),
            volume_fraction=float(wp.fibre_volume_fraction),
            layer_offset_um=float(wp.layer_offset_um),
            depth_um=float(cut.depth_um),
            cut_length_um=float(cut.length_um),
            start_gap_um=float(cut.start_gap_um),
            ramp_um=float(cut.ramp_um),
            speed_mm_per_min=float(cut.speed_mm_per_min),
            micro_zone_depth_um=float(wp.micro_zone_depth_um),
            ahead_um=float(wp.ahead_um),
            ehm_depth_um=float(wp.ehm_depth_um),
            ehm_element_size_um=float(wp.ehm_element_size_um),
            edge_radius_um=float(tool.edge_radius_um),
            rake_deg=float(tool.rake_deg),
            clearance_deg=float(tool.clearance_deg),
            rake_face_length_um=float(tool.rake_face_length_um),
            flank_face_length_um=float(tool.flank_face_length_um),
            resolution_um=resolution,
            method=kind,
        )

    # --- queries --------------------------------------------------------------------
    @property
    def cutting_plane_y_um(self) -> float:
        return -self.depth_um

    @property
    def tool_travel_um(self) -> float:
        return self.tool_end_um[0] - self.tool_start_um[0]

    @property
    def strip_z_um(self) -> tuple[float, float]:
        """z range of the simulated strip (3D: 0 to s/2; 2D: (0, 0))."""
        return (0.0, self.layout.strip_width_um)

    def zone_at(self, points) -> np.ndarray:
        """Zone (int8: 0 micro, 1 EHM, −1 outside the workpiece) at points (n, 2|3), µm.

        The boundary y = micro bottom belongs to the micro zone; in 3D a point outside the
        strip 0 ≤ z ≤ s/2 is outside.
        """
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        out = np.full(p.shape[0], OUTSIDE, dtype=np.int8)
        inside = self.workpiece.contains(p)
        if p.shape[1] == 3 and self.dimension == 3:
            z0, z1 = self.strip_z_um
            inside &= (p[:, 2] >= z0) & (p[:, 2] <= z1)
        out[inside] = EHM
        out[inside & (p[:, 1] >= self.micro_zone.y0)] = MICRO
        return out

    def phase_at(self, points) -> np.ndarray:
        """Phase of the fibre layout (0 matrix, 1 fibre), µm; meaningful in the micro zone."""
        return self.layout.phase_at(points)

    def tool_position_at(self, travel_um: float) -> tuple[float, float]:
        """Lowest point of the tool after `travel_um` of travel from the start."""
        return (self.tool_start_um[0] + travel_um, self.tool_start_um[1])

    def _sample_micro_fraction(self) -> float:
        b = self.micro_zone
        step = 0.25 * self.resolution_um
        volume = b.width * b.height * (self.layout.strip_width_um if self.dimension == 3 else 1.0)
        ndim = 3 if self.dimension == 3 else 2
        if volume / step**ndim > _FRACTION_SAMPLES_MAX:
            step = (volume / _FRACTION_SAMPLES_MAX) ** (1.0 / ndim)
        nz = max(1, math.ceil(self.layout.strip_width_um / step)) if self.dimension == 3 else 1
        nx = max(1, math.ceil(b.width / step))
        ny = max(1, math.ceil(b.height / step))
        x = b.x0 + (np.arange(nx) + 0.5) * (b.width / nx)
        y = b.y0 + (np.arange(ny) + 0.5) * (b.height / ny)
        if self.dimension == 3:
            z = (np.arange(nz) + 0.5) * (self.layout.strip_width_um / nz)
            X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
            pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
        else:
            X, Y = np.meshgrid(x, y, indexing="ij")
            pts = np.column_stack([X.ravel(), Y.ravel()])
        return float(self.layout.phase_at(pts).mean())

    # --- output ---------------------------------------------------------------------
    def phase_map(self, step_um: float | None = None):
        """Phase sampled on a cell-centred grid over the micro zone (3D: on z = 0).

        Returns (x_um (nx,), y_um (ny,), phase int8 (ny, nx)).
        """
        b = self.micro_zone
        step = 0.5 * self.resolution_um if step_um is None else float(step_um)
        nx = max(1, math.ceil(b.width / step))
        ny = max(1, math.ceil(b.height / step))
        x = b.x0 + (np.arange(nx) + 0.5) * (b.width / nx)
        y = b.y0 + (np.arange(ny) + 0.5) * (b.height / ny)
        X, Y = np.meshgrid(x, y)
        phase = self.layout.phase_at(np.column_stack([X.ravel(), Y.ravel()])).reshape(ny, nx)
        return x, y, phase

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays stored under `/scene` (units in the names; docs/results-format.md)."""
        x, y, phase = self.phase_map()
        m = self.micro_zone
        smin, smax = self.layout.normal_range_of_box(m.x0, m.x1, m.y0, m.y1)
        out = {
            "workpiece_box_um": self.workpiece.as_array(),
            "micro_zone_box_um": self.micro_zone.as_array(),
            "ehm_zone_box_um": self.ehm_zone.as_array(),
            "strip_z_um": np.array(self.strip_z_um, dtype=np.float64),
            "tool_outline_um": self.tool.outline(),
            "tool_geom_um": self.tool.geom,
            "tool_start_um": np.array(self.tool_start_um, dtype=np.float64),
            "tool_end_um": np.array(self.tool_end_um, dtype=np.float64),
            "fibre_axis": self.layout.fibre_axis,
            "fibre_centrelines_um": self.layout.centrelines_crossing(smin, smax),
            "phase_map": phase,
            "phase_map_x_um": x,
            "phase_map_y_um": y,
        }
        if self.dimension == 2:
            out["interfaces_um"] = self.layout.interfaces_in_box(m.x0, m.x1, m.y0, m.y1)
        return out

    def summary(self) -> dict:
        """Scalars describing the scene (stored as attributes of `/scene`)."""
        d = {
            "dimension": self.dimension,
            "method": self.method,
            "resolution_um": self.resolution_um,
            "depth_um": self.depth_um,
            "cutting_plane_y_um": self.cutting_plane_y_um,
            "cut_length_um": self.cut_length_um,
            "start_gap_um": self.start_gap_um,
            "ramp_um": self.ramp_um,
            "speed_mm_per_min": self.speed_mm_per_min,
            "tool_front_um": self.tool_front_um,
            "tool_travel_um": self.tool_travel_um,
            "tool_contact_x_um": self.tool_contact_x_um,
            "workpiece_length_um": self.workpiece.width,
            "workpiece_depth_um": -self.workpiece.y0,
            "micro_zone_depth_um": self.micro_zone_depth_um,
            "micro_zone_height_um": self.micro_zone.height,
            "ahead_um": self.ahead_um,
            "ehm_depth_um": self.ehm_depth_um,
            "ehm_element_size_um": self.ehm_element_size_um,
            "micro_fibre_fraction": self.micro_fibre_fraction,
            "damage_depth_rule_um": rules.damage_depth_um(self.layout.theta_deg),
            "edge_radius_um": self.tool.edge_radius,
            "rake_deg": self.tool.rake_deg,
            "clearance_deg": self.tool.clearance_deg,
            "wedge_deg": self.tool.wedge_deg,
        }
        d.update(self.layout.summary())
        return d


def build_scene(case) -> Scene:
    """Scene of a validated case (config model); raises ValueError naming the fields."""
    return Scene.from_case(case)
