"""The rigid tool: rake face, clearance (flank) face and the edge fillet tangent to both.

Frame and angles as DESIGN.md: the tool travels in +x; the rake angle α is measured from the
y axis (α > 0 tilts the rake face back, away from the travel); the clearance angle γ is
measured between the flank face and the machined surface; wedge angle = 90° − α − γ.

Geometry: the tool is the Minkowski sum of an *inner* triangle with a disc of the edge
radius r. The inner triangle has its apex at the fillet centre C and its two sides along the
rake and flank directions, of the configured face lengths, so the straight faces of the tool
are exactly `rake_length` and `flank_length` long and the fillet is tangent to both. The
signed distance is therefore exact: φ(p) = φ_triangle(p) − r (negative inside the tool). The
far corners are rounded with r too, harmlessly far from the cut.

Coordinates of the geometry array are relative to the tool's *reference point*, the lowest
point of the fillet, which sits on the nominal cutting plane. SI (metres) inside kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cfrpcut.engine.tool_sdf import GEOM_SIZE, tool_sdf, tool_sdf_many  # noqa: F401

# The geometry array `geom` handed to the kernels of engine/tool_sdf.py (relative to the
# lowest point): [r, ax, ay, bx, by, cx, cy], the inner triangle counter-clockwise, a = centre.


def tool_geometry(edge_radius: float, rake_deg: float, clearance_deg: float,
                  rake_length: float, flank_length: float) -> np.ndarray:
    """The `geom` array for kernels; lengths in any one unit (SI in solvers)."""
    a = math.radians(rake_deg)
    g = math.radians(clearance_deg)
    r = float(edge_radius)
    centre = np.array([0.0, r])
    t_rake = np.array([-math.sin(a), math.cos(a)])  # up the rake face, away from the edge
    t_flank = np.array([-math.cos(g), math.sin(g)])  # back along the flank face
    p_rake = centre + rake_length * t_rake
    p_flank = centre + flank_length * t_flank
    # counter-clockwise order: centre -> rake end -> flank end is clockwise when the rake end is
    # up and the flank end is behind; check the signed area and order accordingly
    tri = [centre, p_rake, p_flank]
    area2 = (tri[1][0] - tri[0][0]) * (tri[2][1] - tri[0][1]) - (tri[1][1] - tri[0][1]) * (tri[2][0] - tri[0][0])
    if area2 < 0.0:
        tri = [centre, p_flank, p_rake]
    return np.array([r, *tri[0], *tri[1], *tri[2]], dtype=np.float64)


@dataclass(frozen=True)
class ToolProfile:
    """The tool in plain numbers (any consistent length unit)."""

    edge_radius: float
    rake_deg: float
    clearance_deg: float
    rake_length: float
    flank_length: float

    @property
    def wedge_deg(self) -> float:
        return 90.0 - self.rake_deg - self.clearance_deg

    @property
    def geom(self) -> np.ndarray:
        return tool_geometry(self.edge_radius, self.rake_deg, self.clearance_deg,
                             self.rake_length, self.flank_length)

    def signed_distance(self, points, position=(0.0, 0.0)):
        """φ (n,) and outward normals (n, 2) at points (n, 2), tool lowest point at `position`."""
        pts = np.ascontiguousarray(np.atleast_2d(points), dtype=np.float64)
        return tool_sdf_many(pts, float(position[0]), float(position[1]), self.geom)

    def outline(self, n_arc: int = 32) -> np.ndarray:
        """Closed outline polyline (m, 2) relative to the lowest point, for plots."""
        r = self.edge_radius
        a = math.radians(self.rake_deg)
        g = math.radians(self.clearance_deg)
        c = np.array([0.0, r])
        ang = np.linspace(-math.pi / 2 - g, a, n_arc)  # from the flank normal to the rake normal
        arc = c + r * np.column_stack([np.cos(ang), np.sin(ang)])
        rake_end = arc[-1] + self.rake_length * np.array([-math.sin(a), math.cos(a)])
        flank_end = arc[0] + self.flank_length * np.array([-math.cos(g), math.sin(g)])
        return np.vstack([flank_end, arc, rake_end, flank_end])
