"""Particles of a 2D SPH cutting scene: a square lattice over the workpiece (docs/sph.md,
"Cutting scene").

Pure orchestration (numpy, no Numba): from a `Scene` (µm, docs/scene.md) to SI particle
arrays. Each particle stands for one s × s cell of the workpiece: centres at
(x0 + (i + ½)s, y0 + (j + ½)s), so the top row sits s/2 below the free surface and the
contact offset s/2 puts the particle's surface on y = 0.

- phase: 0 matrix, 1 fibre (`scene.phase_at`) in the micro zone, 2 EHM in the EHM zone
  (the EHM zone is SPH particles with EHM properties for now: recorded in /provenance);
- mass per unit width m = ρ_phase s² (kg/m), the phase's density from the case;
- fixed DOFs: `fixed_layers` layers of the same lattice beyond the far end (x > x1) and
  below the bottom (y < y0), outside the workpiece, which the free particles tile as the FEM
  mesh does (≥ 2h by the config's rule, so every free particle has full kernel support);
- EHM flag: phase 2 (tool contact with it is a health failure, engine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MATRIX = 0
FIBRE = 1
EHM = 2


@dataclass
class Particles:
    """SI particle arrays of a 2D scene. x (n, 2) m; phase (n,) int64; mass (n,) kg/m;
    rho0 (n,) kg/m³; fixed (n, 2) bool; offset (n,) m; ehm (n,) uint8; spacing m."""

    x: np.ndarray
    phase: np.ndarray
    mass: np.ndarray
    rho0: np.ndarray
    fixed: np.ndarray
    offset: np.ndarray
    ehm: np.ndarray
    spacing: float

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def counts(self) -> dict:
        return {"n_particles": int(self.n),
                "n_matrix": int(np.sum(self.phase == MATRIX)),
                "n_fibre": int(np.sum(self.phase == FIBRE)),
                "n_ehm": int(np.sum(self.phase == EHM)),
                "n_fixed": int(np.sum(self.fixed[:, 0]))}


def lattice_in_box(x0, x1, y0, y1, s):
    """Cell centres of an s-lattice filling [x0, x1] × [y0, y1] (same unit as s), row-major
    (x fastest, bottom row first). The number of cells per direction is round(L/s): the box
    is covered exactly when L is a multiple of s, within s/2 otherwise."""
    nx = max(1, int(round((x1 - x0) / s)))
    ny = max(1, int(round((y1 - y0) / s)))
    gx, gy = np.meshgrid(x0 + s * (np.arange(nx) + 0.5), y0 + s * (np.arange(ny) + 0.5))
    return np.column_stack([gx.ravel(), gy.ravel()])


def scene_particles(scene, *, spacing_um: float, fixed_layers: int, densities: dict) -> Particles:
    """Particles of `scene` (docs/scene.md frame, µm in, SI out).

    densities: {"matrix": kg/m³, "fibre": kg/m³, "ehm": kg/m³}. fixed_layers: thickness of
    the fixed layers below the bottom and beyond the far end, in spacings.
    """
    s = float(spacing_um)
    wp = scene.workpiece
    free = lattice_in_box(wp.x0, wp.x1, wp.y0, wp.y1, s)
    # the fixed layers continue the lattice beyond the far end and below the bottom, so that
    # the free particles tile the workpiece the FEM meshes, whose face nodes it fixes
    cols, rows = np.unique(free[:, 0]), np.unique(free[:, 1])
    k = np.arange(1, fixed_layers + 1)
    gx, gy = np.meshgrid(np.concatenate([cols, cols[-1] + k * s]),
                         np.concatenate([rows[0] - k[::-1] * s, rows]))
    p_um = np.column_stack([gx.ravel(), gy.ravel()])
    outside = (p_um[:, 0] > cols[-1]) | (p_um[:, 1] < rows[0])
    # a fixed particle takes the material of the nearest free lattice point: it does not move,
    # but its stress follows the velocity gradient its free neighbours give it, like any particle
    inside = np.column_stack([np.minimum(p_um[:, 0], cols[-1]), np.maximum(p_um[:, 1], rows[0])])
    zone = np.asarray(scene.zone_at(inside))
    if np.any(zone < 0):
        raise ValueError("a lattice point fell outside the workpiece (scene/zones)")
    phase = np.where(zone == 1, EHM, np.asarray(scene.phase_at(inside)).astype(np.int64)).astype(np.int64)
    rho = np.empty(phase.shape[0])
    rho[phase == MATRIX] = densities["matrix"]
    rho[phase == FIBRE] = densities["fibre"]
    rho[phase == EHM] = densities["ehm"]
    s_m = s * 1e-6
    mass = rho * s_m * s_m
    fixed = np.column_stack([outside, outside])
    return Particles(x=np.ascontiguousarray(p_um * 1e-6), phase=phase, mass=mass, rho0=rho,
                     fixed=fixed, offset=np.full(phase.shape[0], 0.5 * s_m),
                     ehm=(phase == EHM).astype(np.uint8), spacing=s_m)
