"""Signed distance to the rigid tool, as Numba kernels (the tool's shape is built in scene/tool.py).

The tool is the Minkowski sum of an inner triangle with a disc of the edge radius r, so
φ(p) = φ_triangle(p) − r exactly (negative inside the tool). `geom` = [r, ax, ay, bx, by,
cx, cy]: r and the inner triangle counter-clockwise, relative to the tool's reference point
(the lowest point of the edge fillet). SI inside the solvers.
"""

import math

import numpy as np
from numba import njit

GEOM_SIZE = 7


@njit(cache=True, inline="always")
def _segment_closest(px, py, ax, ay, bx, by):
    ex = bx - ax
    ey = by - ay
    ll = ex * ex + ey * ey
    s = ((px - ax) * ex + (py - ay) * ey) / ll
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    qx = ax + s * ex
    qy = ay + s * ey
    return qx, qy, (px - qx) * (px - qx) + (py - qy) * (py - qy)


@njit(cache=True)
def tool_sdf(px, py, tool_x, tool_y, geom):
    """Signed distance φ from point (px, py) to the tool whose lowest point is (tool_x, tool_y).

    Returns (φ, nx, ny): φ < 0 inside the tool; n the unit outward normal of the tool surface
    at the nearest point (the direction that pushes a penetrating node out).
    """
    r = geom[0]
    x = px - tool_x
    y = py - tool_y
    best = 1e300
    qbx = 0.0
    qby = 0.0
    inside = True
    nfx = 0.0
    nfy = 0.0
    for k in range(3):
        ax = geom[1 + 2 * k]
        ay = geom[2 + 2 * k]
        kb = (k + 1) % 3
        bx = geom[1 + 2 * kb]
        by = geom[2 + 2 * kb]
        # counter-clockwise triangle: the outward normal of edge a->b is (ey, -ex)/|e|
        ex = bx - ax
        ey = by - ay
        if (x - ax) * ey - (y - ay) * ex > 0.0:
            inside = False
        qx, qy, d2 = _segment_closest(x, y, ax, ay, bx, by)
        if d2 < best:
            best = d2
            qbx = qx
            qby = qy
            el = math.sqrt(ex * ex + ey * ey)
            nfx = ey / el
            nfy = -ex / el
    dist = math.sqrt(best)
    if dist > 1e-12 * r:
        nx = (x - qbx) / dist
        ny = (y - qby) / dist
        if inside:
            nx = -nx
            ny = -ny
    else:  # on the inner triangle's boundary: the edge normal
        nx = nfx
        ny = nfy
    phi = -dist - r if inside else dist - r
    return phi, nx, ny


@njit(cache=True)
def tool_sdf_many(points, tool_x, tool_y, geom):
    """Vectorised `tool_sdf` over points (n, 2): returns φ (n,) and normals (n, 2)."""
    n = points.shape[0]
    phi = np.empty(n)
    normal = np.empty((n, 2))
    for i in range(n):
        phi[i], normal[i, 0], normal[i, 1] = tool_sdf(points[i, 0], points[i, 1], tool_x, tool_y, geom)
    return phi, normal
