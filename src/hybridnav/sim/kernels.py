"""Compiled geometry kernels: ray casting, clearance and collision (the noise: :mod:`hybridnav.sim.noise`).

All functions here are numba ``@njit`` functions on plain arrays, in the map frame (metres, radians).
The scene is packed into a few arrays so one kernel call can serve N robots:

* ``boxes``   (B, 7): cx, cy, cos(yaw), sin(yaw), half_length, half_width, material
* ``circles`` (C, 4): cx, cy, radius, material
* ``segs``    (S, 5): x0, y0, x1, y1, material (polygon edges and line strings)
* ``polys``   (P, 2): [start, end) ranges into ``segs`` of closed polygons (for containment)
* ``grid``    (H, W) uint8, 1 = occupied; row 0 is the bottom row (smallest y) as in ROS OccupancyGrid
* ``gmeta``   (6,): origin_x, origin_y, cos(origin_yaw), sin(origin_yaw), resolution, material

A ray is an origin (ox, oy) and a unit direction (dx, dy); a hit is the distance t >= 0 along it,
``inf`` when nothing is hit. A ray whose origin lies inside a solid gives t = 0.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.geometry import wrap_angle as _wrap_angle
from hybridnav.sim.layout import (
    BOX_COS,
    BOX_HALF_L,
    BOX_HALF_W,
    BOX_MAT,
    BOX_SIN,
    BOX_X,
    BOX_Y,
    CIRCLE_MAT,
    CIRCLE_R,
    CIRCLE_X,
    CIRCLE_Y,
    GRID_COS,
    GRID_MAT,
    GRID_OX,
    GRID_OY,
    GRID_RES,
    GRID_SIN,
)

INF = np.inf


# --------------------------------------------------------------------------------------------------------------
# ray - primitive intersection
# --------------------------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def ray_circle(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, r: float) -> float:
    """Distance along a unit ray to a solid disc; 0 when the origin is inside, inf when missed."""
    fx = ox - cx
    fy = oy - cy
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return 0.0
    b = fx * dx + fy * dy
    if b >= 0.0:
        return INF
    disc = b * b - c
    if disc < 0.0:
        return INF
    return -b - math.sqrt(disc)


@njit(cache=True, inline="always")
def ray_box(
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    cx: float,
    cy: float,
    co: float,
    si: float,
    hl: float,
    hw: float,
) -> float:
    """Distance along a unit ray to a solid oriented box (slab test in the box frame)."""
    px = ox - cx
    py = oy - cy
    lx = co * px + si * py
    ly = -si * px + co * py
    ldx = co * dx + si * dy
    ldy = -si * dx + co * dy
    tmin = 0.0
    tmax = INF
    if abs(ldx) < 1e-15:
        if lx < -hl or lx > hl:
            return INF
    else:
        inv = 1.0 / ldx
        t1 = (-hl - lx) * inv
        t2 = (hl - lx) * inv
        if t1 > t2:
            t1, t2 = t2, t1
        tmin = max(tmin, t1)
        tmax = min(tmax, t2)
        if tmin > tmax:
            return INF
    if abs(ldy) < 1e-15:
        if ly < -hw or ly > hw:
            return INF
    else:
        inv = 1.0 / ldy
        t1 = (-hw - ly) * inv
        t2 = (hw - ly) * inv
        if t1 > t2:
            t1, t2 = t2, t1
        tmin = max(tmin, t1)
        tmax = min(tmax, t2)
        if tmin > tmax:
            return INF
    return tmin


@njit(cache=True, inline="always")
def ray_segment(ox: float, oy: float, dx: float, dy: float, x0: float, y0: float, x1: float, y1: float) -> float:
    """Distance along a unit ray to a line segment; inf when missed or parallel."""
    ex = x1 - x0
    ey = y1 - y0
    den = dx * ey - dy * ex
    if abs(den) < 1e-15:
        return INF
    wx = x0 - ox
    wy = y0 - oy
    t = (wx * ey - wy * ex) / den
    u = (wx * dy - wy * dx) / den
    if t < 0.0 or u < 0.0 or u > 1.0:
        return INF
    return t


@njit(cache=True)
def ray_grid(ox: float, oy: float, dx: float, dy: float, max_t: float, grid: np.ndarray, gmeta: np.ndarray) -> float:
    """Exact grid traversal (Amanatides-Woo DDA) to the first occupied cell; inf beyond ``max_t``.

    Cells outside the grid count as free. The returned distance is where the ray enters the cell.
    """
    h, w = grid.shape
    if h == 0 or w == 0:
        return INF
    res = gmeta[GRID_RES]
    co = gmeta[GRID_COS]
    si = gmeta[GRID_SIN]
    px = ox - gmeta[GRID_OX]
    py = oy - gmeta[GRID_OY]
    # into grid-frame cell units
    gx = (co * px + si * py) / res
    gy = (-si * px + co * py) / res
    gdx = co * dx + si * dy
    gdy = -si * dx + co * dy
    t_lim = max_t / res
    # clip the ray to the grid rectangle [0, w] x [0, h]
    t0 = 0.0
    t1 = t_lim
    if abs(gdx) < 1e-15:
        if gx < 0.0 or gx >= w:
            return INF
    else:
        a = (0.0 - gx) / gdx
        b = (w - gx) / gdx
        if a > b:
            a, b = b, a
        t0 = max(t0, a)
        t1 = min(t1, b)
    if abs(gdy) < 1e-15:
        if gy < 0.0 or gy >= h:
            return INF
    else:
        a = (0.0 - gy) / gdy
        b = (h - gy) / gdy
        if a > b:
            a, b = b, a
        t0 = max(t0, a)
        t1 = min(t1, b)
    if t0 > t1:
        return INF
    sx = gx + gdx * t0
    sy = gy + gdy * t0
    ix = int(math.floor(sx))
    iy = int(math.floor(sy))
    if ix >= w:
        ix = w - 1
    if iy >= h:
        iy = h - 1
    if ix < 0:
        ix = 0
    if iy < 0:
        iy = 0
    if gdx > 0.0:
        stepx = 1
        tmaxx = t0 + ((ix + 1) - sx) / gdx
        tdx = 1.0 / gdx
    elif gdx < 0.0:
        stepx = -1
        tmaxx = t0 + (ix - sx) / gdx
        tdx = -1.0 / gdx
    else:
        stepx = 0
        tmaxx = INF
        tdx = INF
    if gdy > 0.0:
        stepy = 1
        tmaxy = t0 + ((iy + 1) - sy) / gdy
        tdy = 1.0 / gdy
    elif gdy < 0.0:
        stepy = -1
        tmaxy = t0 + (iy - sy) / gdy
        tdy = -1.0 / gdy
    else:
        stepy = 0
        tmaxy = INF
        tdy = INF
    t = t0
    while t <= t1:
        if grid[iy, ix] != 0:
            hit: float = t * res
            return hit
        if tmaxx < tmaxy:
            t = tmaxx
            tmaxx += tdx
            ix += stepx
            if ix < 0 or ix >= w:
                return INF
        else:
            t = tmaxy
            tmaxy += tdy
            iy += stepy
            if iy < 0 or iy >= h:
                return INF
    return INF


@njit(cache=True)
def cast_static(
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    max_t: float,
    boxes: np.ndarray,
    circles: np.ndarray,
    segs: np.ndarray,
    grid: np.ndarray,
    gmeta: np.ndarray,
) -> tuple[float, int]:
    """Nearest hit of one ray against the static scene: (distance, material), (inf, -1) when none."""
    best = INF
    mat = -1
    for i in range(boxes.shape[0]):
        t = ray_box(
            ox,
            oy,
            dx,
            dy,
            boxes[i, BOX_X],
            boxes[i, BOX_Y],
            boxes[i, BOX_COS],
            boxes[i, BOX_SIN],
            boxes[i, BOX_HALF_L],
            boxes[i, BOX_HALF_W],
        )
        if t < best:
            best = t
            mat = int(boxes[i, BOX_MAT])
    for i in range(circles.shape[0]):
        t = ray_circle(ox, oy, dx, dy, circles[i, CIRCLE_X], circles[i, CIRCLE_Y], circles[i, CIRCLE_R])
        if t < best:
            best = t
            mat = int(circles[i, CIRCLE_MAT])
    for i in range(segs.shape[0]):
        t = ray_segment(ox, oy, dx, dy, segs[i, 0], segs[i, 1], segs[i, 2], segs[i, 3])
        if t < best:
            best = t
            mat = int(segs[i, 4])
    if grid.shape[0] > 0:
        t = ray_grid(ox, oy, dx, dy, min(best, max_t), grid, gmeta)
        if t < best:
            best = t
            mat = int(gmeta[GRID_MAT])
    return best, mat


@njit(cache=True)
def cast_dynamic(
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    best: float,
    mat: int,
) -> tuple[float, int]:
    """Improve (best, mat) with one env's moving boxes (D, 7) and circles (D, 4)."""
    for i in range(dboxes.shape[0]):
        t = ray_box(
            ox,
            oy,
            dx,
            dy,
            dboxes[i, BOX_X],
            dboxes[i, BOX_Y],
            dboxes[i, BOX_COS],
            dboxes[i, BOX_SIN],
            dboxes[i, BOX_HALF_L],
            dboxes[i, BOX_HALF_W],
        )
        if t < best:
            best = t
            mat = int(dboxes[i, BOX_MAT])
    for i in range(dcircles.shape[0]):
        t = ray_circle(ox, oy, dx, dy, dcircles[i, CIRCLE_X], dcircles[i, CIRCLE_Y], dcircles[i, CIRCLE_R])
        if t < best:
            best = t
            mat = int(dcircles[i, CIRCLE_MAT])
    return best, mat


# --------------------------------------------------------------------------------------------------------------
# clearance: distance from a point to the nearest solid (0 inside)
# --------------------------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def dist_point_segment(px: float, py: float, x0: float, y0: float, x1: float, y1: float) -> float:
    ex = x1 - x0
    ey = y1 - y0
    ll = ex * ex + ey * ey
    if ll <= 0.0:
        return math.hypot(px - x0, py - y0)
    u = ((px - x0) * ex + (py - y0) * ey) / ll
    u = min(1.0, max(0.0, u))
    return math.hypot(px - (x0 + u * ex), py - (y0 + u * ey))


@njit(cache=True, inline="always")
def dist_point_box(px: float, py: float, cx: float, cy: float, co: float, si: float, hl: float, hw: float) -> float:
    qx = px - cx
    qy = py - cy
    lx = abs(co * qx + si * qy) - hl
    ly = abs(-si * qx + co * qy) - hw
    ax = max(lx, 0.0)
    ay = max(ly, 0.0)
    return math.hypot(ax, ay)


@njit(cache=True)
def point_in_polys(px: float, py: float, segs: np.ndarray, polys: np.ndarray) -> bool:
    """Crossing-number test against the closed polygons whose edges ``polys`` indexes in ``segs``."""
    for p in range(polys.shape[0]):
        inside = False
        for i in range(polys[p, 0], polys[p, 1]):
            x0 = segs[i, 0]
            y0 = segs[i, 1]
            x1 = segs[i, 2]
            y1 = segs[i, 3]
            if (y0 > py) != (y1 > py):
                xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
                if px < xc:
                    inside = not inside
        if inside:
            return True
    return False


@njit(cache=True)
def grid_clearance(px: float, py: float, radius: float, grid: np.ndarray, gmeta: np.ndarray) -> float:
    """Distance from a point to the nearest occupied cell within ``radius`` (else ``radius``)."""
    h, w = grid.shape
    if h == 0:
        return INF
    res = gmeta[GRID_RES]
    co = gmeta[GRID_COS]
    si = gmeta[GRID_SIN]
    qx = px - gmeta[GRID_OX]
    qy = py - gmeta[GRID_OY]
    gx = co * qx + si * qy
    gy = -si * qx + co * qy
    i0 = max(0, int(math.floor((gx - radius) / res)))
    i1 = min(w - 1, int(math.floor((gx + radius) / res)))
    j0 = max(0, int(math.floor((gy - radius) / res)))
    j1 = min(h - 1, int(math.floor((gy + radius) / res)))
    best = radius
    for j in range(j0, j1 + 1):
        cy0 = j * res
        ddy = max(cy0 - gy, 0.0, gy - (cy0 + res))
        if ddy >= best:
            continue
        for i in range(i0, i1 + 1):
            if grid[j, i] != 0:
                cx0 = i * res
                ddx = max(cx0 - gx, 0.0, gx - (cx0 + res))
                d = math.hypot(ddx, ddy)
                if d < best:
                    best = d
    return best


@njit(cache=True)
def static_clearance(
    px: float,
    py: float,
    horizon: float,
    boxes: np.ndarray,
    circles: np.ndarray,
    segs: np.ndarray,
    polys: np.ndarray,
    grid: np.ndarray,
    gmeta: np.ndarray,
) -> float:
    """Distance from a point to the nearest static solid, 0 inside one; grids are searched to ``horizon``."""
    best = INF
    for i in range(boxes.shape[0]):
        d = dist_point_box(
            px,
            py,
            boxes[i, BOX_X],
            boxes[i, BOX_Y],
            boxes[i, BOX_COS],
            boxes[i, BOX_SIN],
            boxes[i, BOX_HALF_L],
            boxes[i, BOX_HALF_W],
        )
        best = min(best, d)
    for i in range(circles.shape[0]):
        d = max(0.0, math.hypot(px - circles[i, CIRCLE_X], py - circles[i, CIRCLE_Y]) - circles[i, CIRCLE_R])
        best = min(best, d)
    for i in range(segs.shape[0]):
        d = dist_point_segment(px, py, segs[i, 0], segs[i, 1], segs[i, 2], segs[i, 3])
        best = min(best, d)
    if polys.shape[0] > 0 and point_in_polys(px, py, segs, polys):
        return 0.0
    if grid.shape[0] > 0:
        best = min(best, grid_clearance(px, py, min(best, horizon), grid, gmeta))
    return best


@njit(cache=True)
def dynamic_clearance(px: float, py: float, dboxes: np.ndarray, dcircles: np.ndarray) -> float:
    """Distance from a point to one env's nearest moving solid."""
    best = INF
    for i in range(dboxes.shape[0]):
        d = dist_point_box(
            px,
            py,
            dboxes[i, BOX_X],
            dboxes[i, BOX_Y],
            dboxes[i, BOX_COS],
            dboxes[i, BOX_SIN],
            dboxes[i, BOX_HALF_L],
            dboxes[i, BOX_HALF_W],
        )
        best = min(best, d)
    for i in range(dcircles.shape[0]):
        d = max(0.0, math.hypot(px - dcircles[i, CIRCLE_X], py - dcircles[i, CIRCLE_Y]) - dcircles[i, CIRCLE_R])
        best = min(best, d)
    return best


#: :func:`hybridnav.geometry.wrap_angle`, compiled for the kernels
wrap_angle = njit(cache=True, inline="always")(_wrap_angle)
