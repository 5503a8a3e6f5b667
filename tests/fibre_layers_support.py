"""Test-only scaffolding for the fibre-layer tests (analysis/fibre_failure.py): a lattice
with vertical fibre layers and SPH frames that damage chosen particles. No tests in this module."""

import numpy as np


def fibre_lattice():
    """1 µm cells on x ∈ [−10, 60], y ∈ [−40, 0]; vertical fibres 7.5 µm wide every 12.5 µm
    from x = 0 (cells with their centre in one are fibre): nodes, cells, cell centres (the
    SPH tests' particles), fibre mask."""
    xs, ys = np.arange(-10.0, 61.0), np.arange(-40.0, 1.0)
    nx = xs.size
    nodes = np.array([(x, y) for y in ys for x in xs])
    cells = np.array([(j * nx + i, j * nx + i + 1, (j + 1) * nx + i + 1, (j + 1) * nx + i)
                      for j in range(ys.size - 1) for i in range(nx - 1)])
    c = nodes[cells].mean(axis=1)
    fibre = (c[:, 0] >= 0.0) & (np.mod(c[:, 0], 12.5) < 7.5)
    return nodes, cells, c, fibre


def sph_frames(points, fibre, damaged, tool_x, removed=None):
    """SPH frames of particles at `points` (µm, fixed): `damaged[k]` (a mask) damaged from
    frame k on, `removed[k]` removed as debris from frame k on."""
    d = np.zeros(len(points))
    alive = np.ones(len(points), bool)
    out = []
    for k, tx in enumerate(tool_x):
        d = np.where(damaged.get(k, np.zeros(len(points), bool)), 1.0, d)
        alive = alive & ~(removed or {}).get(k, np.zeros(len(points), bool))
        out.append({"time_s": 1e-7 * k, "step": 10 * k, "position_m": points * 1e-6,
                    "phase": fibre.astype(np.int8), "damage": d.copy(), "alive": alive.copy(),
                    "tool_x_m": tx * 1e-6})
    return out
