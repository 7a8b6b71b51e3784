"""Clearance and collision (numba): how far a point or the robot's body (circle or polygon footprint) is from the
static scene and one env's moving obstacles (m)."""

from __future__ import annotations

import numpy as np
from numba import njit

from hybridnav.sim import footprint as F
from hybridnav.sim import kernels as K
from hybridnav.sim.arrays import StaticScene


@njit(cache=True)
def clearance(x: float, y: float, horizon: float, S: StaticScene, dboxes: np.ndarray, dcircles: np.ndarray) -> float:
    """Distance (m) from a point to the nearest static or moving solid (not the target), 0 inside one."""
    c = K.static_clearance(x, y, horizon, S.boxes, S.circles, S.segs, S.polys, S.grid, S.gmeta)
    return min(c, K.dynamic_clearance(x, y, dboxes, dcircles))


@njit(cache=True)
def body_gap(
    x: float,
    y: float,
    th: float,
    radius: float,
    fp: np.ndarray,
    V: np.ndarray,
    horizon: float,
    S: StaticScene,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
) -> float:
    """The gap (m) between the robot's body at [x, y, th] (map frame) and the nearest solid, searched to
    ``horizon``: for a circle (``fp`` empty) its centre's clearance minus ``radius`` (negative when it overlaps),
    for a polygon ``fp`` (n, 2, robot frame) the posed polygon's exact distance (0 when it touches or overlaps).
    ``V``: (n, 2) scratch space. :func:`body_hits` says whether a gap is a collision."""
    if fp.shape[0] == 0:
        return clearance(x, y, radius + horizon, S, dboxes, dcircles) - radius
    F.pose_footprint(x, y, th, fp, V)
    return F.footprint_clearance(V, horizon, S, dboxes, dcircles)


@njit(cache=True, inline="always")
def body_hits(gap: float, fp: np.ndarray) -> bool:
    """Whether :func:`body_gap`'s ``gap`` is a collision: a circle overlaps (< 0), a polygon touches (<= 0)."""
    return gap < 0.0 if fp.shape[0] == 0 else gap <= 0.0


@njit(cache=True)
def clear_cells(
    x0: float,
    y0: float,
    res: float,
    nx: int,
    ny: int,
    need: float,
    slack: float,
    boxes: np.ndarray,
    circles: np.ndarray,
    segs: np.ndarray,
    polys: np.ndarray,
    grid: np.ndarray,
    gmeta: np.ndarray,
) -> np.ndarray:
    """Whether the centre of each cell (ny, nx; cell size ``res`` m, corner (x0, y0) in the map frame) is at least
    ``need - slack`` m from every static solid (searched to ``need``): where a body of clearance ``need`` fits
    (the spawn region), or with ``need`` half a cell, the cells free of a wall (the costmap of a vector world)."""
    ok = np.zeros((ny, nx), dtype=np.bool_)
    for j in range(ny):
        for i in range(nx):
            px = x0 + (i + 0.5) * res
            py = y0 + (j + 0.5) * res
            ok[j, i] = K.static_clearance(px, py, need, boxes, circles, segs, polys, grid, gmeta) >= need - slack
    return ok
