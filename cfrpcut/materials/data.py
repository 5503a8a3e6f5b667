"""The numbers of the paper's Table 1 and the documented assumptions, defined once.

Units are in the names (GPa, MPa, kg/m³). The config takes its defaults from here and the
kernels get SI numbers from the config; nothing else hard-codes a material constant.
Sources: ../shared/reference/data.md; docs/materials.md repeats every assumption.
"""

from __future__ import annotations

import math

# --- Carbon fibre (Table 1) ------------------------------------------------------------
FIBRE = dict(
    E1_GPa=235.0, E2_GPa=14.0,            # E3 = E2
    nu12=0.2, nu23=0.25,                  # nu13 = nu12
    G12_GPa=28.0, G23_GPa=5.5,            # G13 = G12; G23 as given (data.md: orthotropic by 1.8 %)
    Xt_GPa=3.59, Xc_GPa=3.0,
)
# assumption: PAN fibre density 1.76-1.80 g/cm³ (data.md); mid value
FIBRE_DENSITY_KG_PER_M3 = 1780.0

# --- Epoxy matrix (Table 1) ------------------------------------------------------------
MATRIX = dict(E_GPa=2.96, nu=0.4, yield_MPa=74.7)
# assumption: cured epoxy 1.20 g/cm³ (data.md)
MATRIX_DENSITY_KG_PER_M3 = 1200.0

# assumption (data.md: the paper gives no values): ultimate compressive stress of the matrix.
# Neat aerospace epoxies reach ~110-140 MPa true stress in compression at large strain;
# 120 MPa is taken, reached at the paper's eps_pl_D = 0.32 so that the FEM failure point
# (von Mises = ultimate) and the SPH damage onset (omega_D = 1, Eq. 1) are the same point.
MATRIX_ULTIMATE_MPA = 120.0
MATRIX_EPS_PL_ULTIMATE = 0.32
# shape of the tabulated curve: saturating exponential with decay strain 0.08
_HARDENING_DECAY = 0.08


def matrix_hardening_table(yield_MPa: float = MATRIX["yield_MPa"],
                           ultimate_MPa: float = MATRIX_ULTIMATE_MPA,
                           eps_ultimate: float = MATRIX_EPS_PL_ULTIMATE,
                           n_points: int = 9) -> list[tuple[float, float]]:
    """(equivalent plastic strain, flow stress MPa) pairs, strictly increasing, flat beyond."""
    out = []
    norm = 1.0 - math.exp(-eps_ultimate / _HARDENING_DECAY)
    for k in range(n_points):
        e = eps_ultimate * k / (n_points - 1)
        s = yield_MPa + (ultimate_MPa - yield_MPa) * (1.0 - math.exp(-e / _HARDENING_DECAY)) / norm
        out.append((round(e, 6), round(s, 4)))
    return out


# --- Fibre-matrix interface, FEM cohesive (Table 1) -------------------------------------
# data.md slip: Table 1 prints Gc = 0.05 "N/mm²"; a fracture energy is 0.05 N/mm = 50 J/m².
INTERFACE = dict(normal_strength_MPa=167.5, shear_strength_MPa=25.0, Gc_N_per_mm=0.05)
# assumption: Benzeggagh-Kenane exponent; no effect while GIc = GIIc (data.md)
INTERFACE_BK_EXPONENT = 1.45
# assumption: cohesive penalty stiffness K = kappa * E_matrix / l_element (kappa = 50)
INTERFACE_PENALTY_KAPPA = 50.0

# --- Equivalent homogeneous material (Table 1, as given; data.md) ------------------------
EHM = dict(E1_GPa=142.184, E2_GPa=7.606, nu12=0.28, nu23=0.347, G12_GPa=4.151, G23_GPa=2.824)
# assumption: rule of mixtures at 60 % fibre
EHM_DENSITY_KG_PER_M3 = 0.6 * FIBRE_DENSITY_KG_PER_M3 + 0.4 * MATRIX_DENSITY_KG_PER_M3

# --- SPH degradation (section 2.2) ---------------------------------------------------------
SPH_DAMAGE = dict(D=0.8, eps_pl_D=0.32, d1=0.4, d2=0.8, d3=0.8)

# --- Contact (Table 2) ---------------------------------------------------------------------
FRICTION = 0.3
