"""Exact distance from a polygon footprint to the world's solids (numba): boxes, circles, segments, polygons,
occupancy grids and one env's moving boxes and circles.

A posed footprint ``V`` is an (n, 2) array of its vertices in the map frame (m), in order around the outline. The
distance between two shapes is the smallest distance between their points: 0 when they touch, overlap, or one
holds the other. :func:`footprint_clearance` is checked against shapely in ``tests/sim/test_footprint.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim.arrays import StaticScene
from hybridnav.sim.kernels import dist_point_box, dist_point_segment, point_in_polys
from hybridnav.sim.layout import (
    BOX_COS,
    BOX_HALF_L,
    BOX_HALF_W,
    BOX_SIN,
    BOX_X,
    BOX_Y,
    CIRCLE_R,
    CIRCLE_X,
    CIRCLE_Y,
    GRID_COS,
    GRID_OX,
    GRID_OY,
    GRID_RES,
    GRID_SIN,
)

INF = np.inf


@njit(cache=True)
def pose_footprint(x: float, y: float, th: float, fp: np.ndarray, out: np.ndarray) -> None:
    """Write the robot-frame footprint ``fp`` (n, 2) posed at [x, y, th] (map frame) into ``out`` (n, 2)."""
    c = math.cos(th)
    s = math.sin(th)
    for k in range(fp.shape[0]):
        out[k, 0] = x + c * fp[k, 0] - s * fp[k, 1]
        out[k, 1] = y + s * fp[k, 0] + c * fp[k, 1]


@njit(cache=True, inline="always")
def _orient(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True)
def dist_seg_seg(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float) -> float:
    """Distance (m) between the segments a-b and c-d; 0 when they cross or touch."""
    d1 = _orient(cx, cy, dx, dy, ax, ay)
    d2 = _orient(cx, cy, dx, dy, bx, by)
    d3 = _orient(ax, ay, bx, by, cx, cy)
    d4 = _orient(ax, ay, bx, by, dx, dy)
    if ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and ((d3 > 0 and d4 < 0) or (d3 < 0 and d4 > 0)):
        return 0.0
    return min(
        min(dist_point_segment(ax, ay, cx, cy, dx, dy), dist_point_segment(bx, by, cx, cy, dx, dy)),
        min(dist_point_segment(cx, cy, ax, ay, bx, by), dist_point_segment(dx, dy, ax, ay, bx, by)),
    )


@njit(cache=True)
def point_in_polygon(px: float, py: float, V: np.ndarray) -> bool:
    """Crossing-number test: whether (px, py) lies inside the polygon ``V`` (n, 2)."""
    inside = False
    n = V.shape[0]
    for k in range(n):
        x0 = V[k, 0]
        y0 = V[k, 1]
        x1 = V[(k + 1) % n, 0]
        y1 = V[(k + 1) % n, 1]
        if (y0 > py) != (y1 > py) and px < x0 + (py - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


@njit(cache=True)
def dist_polygon_segment(V: np.ndarray, x0: float, y0: float, x1: float, y1: float, best: float) -> float:
    """min(``best``, distance from the polygon ``V`` to the segment), 0 when the segment is inside it."""
    n = V.shape[0]
    for k in range(n):
        d = dist_seg_seg(V[k, 0], V[k, 1], V[(k + 1) % n, 0], V[(k + 1) % n, 1], x0, y0, x1, y1)
        if d < best:
            best = d
            if best <= 0.0:
                return 0.0
    if point_in_polygon(x0, y0, V):
        return 0.0
    return best


@njit(cache=True)
def dist_polygon_quad(V: np.ndarray, Q: np.ndarray, best: float) -> float:
    """min(``best``, distance between the polygon ``V`` and the quadrilateral ``Q`` (4, 2)), 0 on overlap."""
    for k in range(4):
        best = min(best, dist_polygon_segment(V, Q[k, 0], Q[k, 1], Q[(k + 1) % 4, 0], Q[(k + 1) % 4, 1], best))
        if best <= 0.0:
            return 0.0
    if point_in_polygon(V[0, 0], V[0, 1], Q):  # the polygon inside the quad (the quad inside it: caught above)
        return 0.0
    return best


@njit(cache=True)
def box_corners(cx: float, cy: float, co: float, si: float, hl: float, hw: float, Q: np.ndarray) -> None:
    """The corners (4, 2) of a box of half sizes (hl, hw) at (cx, cy) with heading (co, si), in order."""
    for k in range(4):
        u = hl if k == 0 or k == 3 else -hl
        v = hw if k < 2 else -hw
        Q[k, 0] = cx + co * u - si * v
        Q[k, 1] = cy + si * u + co * v


@njit(cache=True)
def dist_polygon_boxes(
    V: np.ndarray, ccx: float, ccy: float, rc: float, boxes: np.ndarray, best: float, Q: np.ndarray
) -> float:
    """min(``best``, distance from ``V`` to the nearest box (rows of the box layout)); ``(ccx, ccy)``, ``rc``: a
    circle holding ``V``, to skip boxes that cannot be nearer than ``best``; ``Q``: (4, 2) scratch space."""
    for i in range(boxes.shape[0]):
        hl = boxes[i, BOX_HALF_L]
        hw = boxes[i, BOX_HALF_W]
        cx, cy, co, si = boxes[i, BOX_X], boxes[i, BOX_Y], boxes[i, BOX_COS], boxes[i, BOX_SIN]
        if dist_point_box(ccx, ccy, cx, cy, co, si, hl, hw) - rc >= best:  # a lower bound of the distance
            continue
        box_corners(cx, cy, co, si, hl, hw, Q)
        best = dist_polygon_quad(V, Q, best)
        if best <= 0.0:
            return 0.0
    return best


@njit(cache=True)
def dist_polygon_circles(V: np.ndarray, ccx: float, ccy: float, rc: float, circles: np.ndarray, best: float) -> float:
    """min(``best``, distance from ``V`` to the nearest circle (rows of the circle layout)); ``(ccx, ccy)``, ``rc``:
    a circle holding ``V``, to skip circles that cannot be nearer than ``best``."""
    n = V.shape[0]
    for i in range(circles.shape[0]):
        cx = circles[i, CIRCLE_X]
        cy = circles[i, CIRCLE_Y]
        if math.hypot(cx - ccx, cy - ccy) - rc - circles[i, CIRCLE_R] >= best:
            continue
        if point_in_polygon(cx, cy, V):
            return 0.0
        e = INF
        for k in range(n):
            e = min(e, dist_point_segment(cx, cy, V[k, 0], V[k, 1], V[(k + 1) % n, 0], V[(k + 1) % n, 1]))
        best = min(best, max(0.0, e - circles[i, CIRCLE_R]))
        if best <= 0.0:
            return 0.0
    return best


@njit(cache=True)
def dist_polygon_grid(
    V: np.ndarray, horizon: float, grid: np.ndarray, gmeta: np.ndarray, best: float, Q: np.ndarray
) -> float:
    """min(``best``, distance from ``V`` to the nearest occupied cell of the grid within ``horizon`` of ``V``);
    ``Q``: (4, 2) scratch space."""
    h, w = grid.shape
    if h == 0:
        return best
    ox = gmeta[GRID_OX]
    oy = gmeta[GRID_OY]
    co = gmeta[GRID_COS]
    si = gmeta[GRID_SIN]
    res = gmeta[GRID_RES]
    reach = min(horizon, best)
    lo_x = INF
    hi_x = -INF
    lo_y = INF
    hi_y = -INF
    for k in range(V.shape[0]):  # the polygon's bounding box in the grid frame
        qx = V[k, 0] - ox
        qy = V[k, 1] - oy
        gx = co * qx + si * qy
        gy = -si * qx + co * qy
        lo_x = min(lo_x, gx)
        hi_x = max(hi_x, gx)
        lo_y = min(lo_y, gy)
        hi_y = max(hi_y, gy)
    i0 = max(0, int(math.floor((lo_x - reach) / res)))
    i1 = min(w - 1, int(math.floor((hi_x + reach) / res)))
    j0 = max(0, int(math.floor((lo_y - reach) / res)))
    j1 = min(h - 1, int(math.floor((hi_y + reach) / res)))
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            if grid[j, i] == 0:
                continue
            # the cell's distance to the bounding box is a lower bound of its distance to the polygon
            ddx = max(i * res - hi_x, 0.0, lo_x - (i + 1) * res)
            ddy = max(j * res - hi_y, 0.0, lo_y - (j + 1) * res)
            if math.hypot(ddx, ddy) >= best:
                continue
            for k in range(4):
                u = (i + (1 if k == 1 or k == 2 else 0)) * res
                v = (j + (1 if k >= 2 else 0)) * res
                Q[k, 0] = ox + co * u - si * v
                Q[k, 1] = oy + si * u + co * v
            best = dist_polygon_quad(V, Q, best)
            if best <= 0.0:
                return 0.0
    return best


@njit(cache=True)
def footprint_clearance(
    V: np.ndarray, horizon: float, S: StaticScene, dboxes: np.ndarray, dcircles: np.ndarray
) -> float:
    """Distance (m) from the posed footprint ``V`` (n, 2) to the nearest static or moving solid (not the target),
    0 when it touches or overlaps one: exact below ``horizon`` (m), at least ``horizon`` above it (solids farther
    away are skipped, so a collision test, ``horizon`` 0, costs little)."""
    boxes, circles, segs, polys, grid, gmeta = S
    n = V.shape[0]
    ccx = 0.0
    ccy = 0.0
    for k in range(n):
        ccx += V[k, 0] / n
        ccy += V[k, 1] / n
    rc = 0.0
    for k in range(n):
        rc = max(rc, math.hypot(V[k, 0] - ccx, V[k, 1] - ccy))
    Q = np.empty((4, 2))  # one scratch quad for every box and grid cell
    best = dist_polygon_boxes(V, ccx, ccy, rc, boxes, max(horizon, 1e-9), Q)
    if best > 0.0:
        best = dist_polygon_boxes(V, ccx, ccy, rc, dboxes, best, Q)
    if best > 0.0:
        best = dist_polygon_circles(V, ccx, ccy, rc, circles, best)
    if best > 0.0:
        best = dist_polygon_circles(V, ccx, ccy, rc, dcircles, best)
    for i in range(segs.shape[0]):
        if best <= 0.0:
            return 0.0
        if dist_point_segment(ccx, ccy, segs[i, 0], segs[i, 1], segs[i, 2], segs[i, 3]) - rc >= best:
            continue
        best = dist_polygon_segment(V, segs[i, 0], segs[i, 1], segs[i, 2], segs[i, 3], best)
    if best > 0.0 and polys.shape[0] > 0 and point_in_polys(V[0, 0], V[0, 1], segs, polys):
        return 0.0
    if best > 0.0:
        best = dist_polygon_grid(V, horizon, grid, gmeta, best, Q)
    return best
