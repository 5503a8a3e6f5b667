"""The fibre/matrix layout of the micro zone for any fibre orientation θ.

Frame (docs/scene.md): µm throughout this module; x along the cut (the tool travels +x),
x = 0 at the workpiece end where the tool enters; y = 0 at the top free surface, +y out of
it, the nominal cutting plane at y = −depth; z across the width (3D only).

Fibre axis a = (cos θ, sin θ, 0), θ counter-clockwise from +x (DESIGN.md). The in-plane
normal to the fibres is n = (−sin θ, cos θ, 0) (a turned +90°: n = +y at θ = 0). The
*normal coordinate* of a point p is s = (p − R)·n with R = (0, −depth, 0) the point where
the cutting plane meets the workpiece end.

Layer offset: fibre centrelines (2D layer mid-planes, 3D fibre axes) lie at
s = layer_offset + k·P (k integer), P the period normal to the fibres. The default offset 0
puts the cutting plane through a fibre's centreline at θ = 0 (see docs/scene.md for why
that is the paper's arrangement); a positive offset moves the whole pattern by that many µm
along +n.

2D (plane strain): fibre layers of thickness D, period P = D / Vf (rules.layer_period_2d_um).
3D: cylinders of diameter D on a square packing cell of side s = D·sqrt(π / (4 Vf))
(rules.square_cell_3d_um); the fibre axes lie on the symmetry plane z = 0 and on the
mirror images z = j·s; the simulated strip is 0 ≤ z ≤ s/2 (half fibres), with mirror
planes at z = 0 and z = s/2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cfrpcut.scene import rules

MATRIX = 0
FIBRE = 1

# The largest volume fraction each packing can hold: 2D layers touch at Vf = 1; square
# packing of circles touches at π/4.
MAX_VOLUME_FRACTION = {2: 1.0, 3: math.pi / 4.0}


@dataclass(frozen=True)
class FibreLayout:
    """Fibre/matrix pattern in plain numbers (µm, degrees).

    >>> lay = FibreLayout(dimension=2, theta_deg=0.0, fibre_diameter_um=7.5,
    ...                   volume_fraction=0.6, depth_um=15.0)
    >>> lay.period_normal_um
    12.5
    >>> lay.phase_at([[5.0, -15.0], [5.0, -21.0]]).tolist()   # on a centreline; in the matrix
    [1, 0]
    """

    dimension: int
    theta_deg: float
    fibre_diameter_um: float
    volume_fraction: float
    depth_um: float
    layer_offset_um: float = 0.0

    def __post_init__(self):
        if self.dimension not in (2, 3):
            raise ValueError(f"dimension = {self.dimension}: must be 2 or 3")
        if not self.fibre_diameter_um > 0.0:
            raise ValueError(f"workpiece.fibre_diameter_um = {self.fibre_diameter_um}: must be > 0")
        vmax = MAX_VOLUME_FRACTION[self.dimension]
        if not 0.0 < self.volume_fraction < vmax:
            raise ValueError(
                f"workpiece.fibre_volume_fraction = {self.volume_fraction}: must be in (0, {vmax:.4f}) "
                f"for the {self.dimension}D packing"
            )

    @classmethod
    def from_case(cls, case) -> "FibreLayout":
        wp = case.workpiece
        return cls(
            dimension=int(case.dimension),
            theta_deg=float(wp.fibre_orientation_deg),
            fibre_diameter_um=float(wp.fibre_diameter_um),
            volume_fraction=float(wp.fibre_volume_fraction),
            depth_um=float(case.cut.depth_um),
            layer_offset_um=float(wp.layer_offset_um),
        )

    # --- directions and periods -------------------------------------------------------
    @property
    def fibre_axis(self) -> np.ndarray:
        """Unit fibre axis a = (cos θ, sin θ, 0) (3 components also in 2D)."""
        t = math.radians(self.theta_deg)
        return np.array([math.cos(t), math.sin(t), 0.0])

    @property
    def fibre_normal(self) -> np.ndarray:
        """Unit in-plane normal to the fibres n = (−sin θ, cos θ, 0)."""
        t = math.radians(self.theta_deg)
        return np.array([-math.sin(t), math.cos(t), 0.0])

    @property
    def period_normal_um(self) -> float:
        """P: 2D layer period D/Vf, or the side of the 3D square packing cell."""
        return rules.period_normal_um(self.dimension, self.fibre_diameter_um, self.volume_fraction)

    @property
    def period_along_cut_um(self) -> float:
        """p(θ) = min(P / |sin θ|, 30 µm) (DESIGN.md)."""
        return rules.period_along_cut_um(self.theta_deg, self.period_normal_um)

    @property
    def matrix_gap_um(self) -> float:
        """Thinnest matrix between two fibres: the 2D matrix layer, or the 3D minimum fibre gap."""
        return self.period_normal_um - self.fibre_diameter_um

    @property
    def strip_width_um(self) -> float:
        """Width of the simulated 3D strip (s/2, half fibres); 0 in 2D."""
        return 0.5 * self.period_normal_um if self.dimension == 3 else 0.0

    @property
    def reference_point(self) -> np.ndarray:
        """R = (0, −depth, 0): where the cutting plane meets the workpiece end."""
        return np.array([0.0, -self.depth_um, 0.0])

    # --- queries ----------------------------------------------------------------------
    def normal_coordinate(self, points) -> np.ndarray:
        """s = (p − R)·n for points (m, 2) or (m, 3), µm."""
        p = _as_points(points)
        t = math.radians(self.theta_deg)
        return -(p[:, 0]) * math.sin(t) + (p[:, 1] + self.depth_um) * math.cos(t)

    def phase_at(self, points) -> np.ndarray:
        """Phase (int8: 0 matrix, 1 fibre) at points (m, 2) or (m, 3) in µm.

        In 3D, (m, 2) points are taken on the symmetry plane z = 0; a fibre is where the
        distance to the nearest fibre axis is below D/2 (interfaces belong to the matrix).
        """
        p = _as_points(points)
        period = self.period_normal_um
        s = self.normal_coordinate(p) - self.layer_offset_um
        ds = s - period * np.round(s / period)  # distance to the nearest centreline, signed
        half = 0.5 * self.fibre_diameter_um
        if self.dimension == 2 or p.shape[1] == 2:
            d2 = ds * ds
        else:
            z = p[:, 2]
            dz = z - period * np.round(z / period)  # mirror images at z = j·s
            d2 = ds * ds + dz * dz
        return (d2 < half * half).astype(np.int8)

    def centrelines_crossing(self, smin: float, smax: float) -> np.ndarray:
        """Normal coordinates of the fibre centrelines (2D mid-planes, 3D axes) with
        smin − D/2 < s_c < smax + D/2, i.e. of every fibre that reaches into [smin, smax]."""
        period = self.period_normal_um
        half = 0.5 * self.fibre_diameter_um
        k0 = math.ceil((smin - half - self.layer_offset_um) / period)
        k1 = math.floor((smax + half - self.layer_offset_um) / period)
        return self.layer_offset_um + period * np.arange(k0, k1 + 1, dtype=np.float64)

    def normal_range_of_box(self, x0: float, x1: float, y0: float, y1: float) -> tuple[float, float]:
        """Range of the normal coordinate s over the rectangle [x0, x1] × [y0, y1]."""
        corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]], dtype=np.float64)
        s = self.normal_coordinate(corners)
        return float(s.min()), float(s.max())

    def interfaces_in_box(self, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
        """2D: the fibre/matrix interface lines s = const (sorted, µm) that cross the box.

        Each interface is the line {p : (p − R)·n = s}, i.e. parallel to the fibre axis. For
        the FEM mesher: a mesh conforming to these lines resolves every layer.
        """
        if self.dimension != 2:
            raise ValueError("interfaces_in_box is for the 2D layer layout; use centrelines_crossing in 3D")
        smin, smax = self.normal_range_of_box(x0, x1, y0, y1)
        half = 0.5 * self.fibre_diameter_um
        c = self.centrelines_crossing(smin, smax)
        s = np.sort(np.concatenate([c - half, c + half]))
        return s[(s > smin) & (s < smax)]

    def fibre_section_in_plane_y(self) -> tuple[float, float]:
        """Half-axes (along x, along z) of a 3D fibre's cross-section in a plane y = const:
        a half-ellipse stretched by 1/|sin θ| along x (undefined at θ = 0: use planes x = const,
        where the section is a circle)."""
        s = abs(math.sin(math.radians(self.theta_deg)))
        half = 0.5 * self.fibre_diameter_um
        return (half / s if s > 0.0 else math.inf), half

    def resolution_errors(self, resolution_um: float, field: str) -> list[str]:
        """Reasons this layout cannot be resolved at the given particle spacing / seed (µm).

        DESIGN.md / issue 8: fibre diameter and the thinnest matrix (2D layer, 3D gap) must
        each be at least two spacings or seeds. `field` names the resolution field in messages.
        """
        errs = []
        if self.fibre_diameter_um < 2.0 * resolution_um:
            errs.append(
                f"workpiece.fibre_diameter_um = {self.fibre_diameter_um:g} is below two {field} "
                f"(= {2.0 * resolution_um:g} µm)"
            )
        kind = "matrix layer" if self.dimension == 2 else "minimum fibre gap"
        if self.matrix_gap_um < 2.0 * resolution_um:
            errs.append(
                f"workpiece.fibre_volume_fraction = {self.volume_fraction:g}, workpiece.fibre_diameter_um = "
                f"{self.fibre_diameter_um:g}: the {kind} ({self.matrix_gap_um:.3g} µm) is thinner than two "
                f"{field} (= {2.0 * resolution_um:g} µm)"
            )
        return errs

    def summary(self) -> dict:
        return {
            "dimension": self.dimension,
            "fibre_orientation_deg": self.theta_deg,
            "fibre_axis": self.fibre_axis.tolist(),
            "fibre_diameter_um": self.fibre_diameter_um,
            "fibre_volume_fraction": self.volume_fraction,
            "layer_offset_um": self.layer_offset_um,
            "period_normal_um": self.period_normal_um,
            "period_along_cut_um": self.period_along_cut_um,
            "matrix_gap_um": self.matrix_gap_um,
            "strip_width_um": self.strip_width_um,
        }


def _as_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (n, 2) or (n, 3), got {np.shape(points)}")
    return p
