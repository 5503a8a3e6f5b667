"""Scene-sizing rules of DESIGN.md ("Scenes"), as pure functions of plain numbers (µm, degrees).

These rules give the config its derived defaults (micro-zone depth, cut length) and the
steadiness test its block length, so a scene models only what it needs.
"""

from __future__ import annotations

import math

import numpy as np

# The paper's SPH damage depths below the cutting plane (section 4.1.2): 12/24/24 µm at
# 0/45/90°, 48 µm at 135° (the FEM damage depth there), back to 12 µm at 180°.
DAMAGE_DEPTH_TABLE_DEG = (0.0, 45.0, 90.0, 135.0, 180.0)
DAMAGE_DEPTH_TABLE_UM = (12.0, 24.0, 24.0, 48.0, 12.0)

# The paper's chip period at 0° (section 4.1.2: interface crack ~30 µm ahead of the tool).
MAX_PERIOD_ALONG_CUT_UM = 30.0

# Window in which the bouncing back is measured and the recovery tested (DESIGN.md,
# "Bouncing back": converged when the mean surface changed < 0.2 µm over 10 µm of travel).
MEASURING_WINDOW_UM = 10.0


def _by_angle(theta_deg: float, table_um) -> float:
    """A table over DAMAGE_DEPTH_TABLE_DEG, linear between its angles, periodic with 180°."""
    return float(np.interp(float(theta_deg) % 180.0, DAMAGE_DEPTH_TABLE_DEG, table_um))


def damage_depth_um(theta_deg: float) -> float:
    """d(θ): linear through the paper's damage depths, periodic with 180°."""
    return _by_angle(theta_deg, DAMAGE_DEPTH_TABLE_UM)


# The micro zone's depth table: d(θ), but 60 µm at 90° (DESIGN asks for at least d). With
# d(90°) = 24 µm (a 30 µm zone) the 90° interfaces debond down to the tie and the fibres snap
# there; at 60 µm nothing is deleted within 33 µm of the zone's bottom (docs/fem.md
# "Micro-zone depth"). Measured at 0/45/90/135° only; linear between, so deeper, not shallower,
# than d(θ) near 90°.
MICRO_ZONE_DEPTH_TABLE_UM = (12.0, 24.0, 60.0, 48.0, 12.0)


def micro_zone_depth_um(theta_deg: float, depth_of_cut_um: float) -> float:
    """Depth of the resolved zone below the cutting plane: max(2 × depth of cut, z(θ)), z the
    table above (≥ d(θ), DESIGN "Micro zone")."""
    return max(2.0 * depth_of_cut_um, _by_angle(theta_deg, MICRO_ZONE_DEPTH_TABLE_UM))


# Room ahead of the tool's final position: DESIGN's least, 30 µm (for the 0° interface crack),
# but 60 µm at 90°, where the tool's stress field reaches the fixed far face: the micro zone's
# von Mises stress stays above half its peak up to ~28 µm ahead of the tool and is still a
# third of it at 40 µm. With 30 µm, elements at the fixed face failed in three of three FEM
# runs (in a 240 µm cut through the zone's depth) and the last 12.5 µm block of Fc collapsed in
# two; with 60 or 90 µm, neither happened in three runs (docs/fem.md "Long cuts and the room
# ahead of the tool"). At 45° the field has decayed to the far-field level 20 µm ahead; at 135°
# the stress is uniform over 60 µm and 60 µm of room changed nothing systematic. Measured at
# 45/90/135° only; linear between.
AHEAD_TABLE_UM = (30.0, 30.0, 60.0, 30.0, 30.0)


def ahead_um(theta_deg: float) -> float:
    """Workpiece length ahead of the tool's final position: the table above (≥ 30 µm)."""
    return _by_angle(theta_deg, AHEAD_TABLE_UM)


def layer_period_2d_um(fibre_diameter_um: float, volume_fraction: float) -> float:
    """Period normal to the fibres of the 2D layer layout: D / Vf (12.5 µm at 7.5 µm, 60 %)."""
    return fibre_diameter_um / volume_fraction


def square_cell_3d_um(fibre_diameter_um: float, volume_fraction: float) -> float:
    """Side of the square packing cell of the 3D layout: s = D·sqrt(π / (4 Vf))."""
    return fibre_diameter_um * math.sqrt(math.pi / (4.0 * volume_fraction))


def period_normal_um(dimension: int, fibre_diameter_um: float, volume_fraction: float) -> float:
    """P: the layout's period normal to the fibres (2D layers or 3D packing cell)."""
    if dimension == 2:
        return layer_period_2d_um(fibre_diameter_um, volume_fraction)
    return square_cell_3d_um(fibre_diameter_um, volume_fraction)


def period_along_cut_um(theta_deg: float, period_normal: float) -> float:
    """p(θ) = min(P / |sin θ|, 30 µm)."""
    s = abs(math.sin(math.radians(theta_deg)))
    if s * MAX_PERIOD_ALONG_CUT_UM <= period_normal:
        return MAX_PERIOD_ALONG_CUT_UM
    return period_normal / s


def flank_contact_length_um(bouncing_back_um: float, clearance_deg: float) -> float:
    """Length behind the edge over which the recovered surface touches the flank: bb / tan γ."""
    return bouncing_back_um / math.tan(math.radians(clearance_deg))


def default_cut_length_um(
    theta_deg: float,
    depth_of_cut_um: float,
    edge_radius_um: float,
    clearance_deg: float,
    period_normal: float,
) -> float:
    """DESIGN.md "Cut length": transient (≈ depth of cut) + 2 p(θ) + flank contact + window.

    The flank contact length uses the edge radius as the expected bouncing back (the paper's
    0° finding, section 4.3).
    """
    return (
        depth_of_cut_um
        + 2.0 * period_along_cut_um(theta_deg, period_normal)
        + flank_contact_length_um(edge_radius_um, clearance_deg)
        + MEASURING_WINDOW_UM
    )
