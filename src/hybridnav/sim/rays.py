"""Ray casting (numba): fans of rays against the static scene (:class:`~hybridnav.sim.arrays.StaticScene`), one env's
moving obstacles and the target's tiers (:class:`~hybridnav.sim.arrays.TargetShape`); the LiDAR and the camera both
cast through here. Origins and directions in the map frame (m); distances along unit directions (m)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim import kernels as K
from hybridnav.sim.arrays import StaticScene, TargetShape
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
    GRID_MAT,
    SHAPE_BOX,
    TIER_HALF_L,
    TIER_HALF_W,
    TIER_SHAPE,
)

INF = np.inf


@njit(cache=True, inline="always")
def ray_tier(ox: float, oy: float, dx: float, dy: float, tg: np.ndarray, tiers: np.ndarray, ti: int) -> float:
    """Distance along a ray to tier ``ti`` of the target standing at ``tg = [x, y, cos, sin]``."""
    if tiers[ti, TIER_SHAPE] == SHAPE_BOX:
        return K.ray_box(ox, oy, dx, dy, tg[0], tg[1], tg[2], tg[3], tiers[ti, TIER_HALF_L], tiers[ti, TIER_HALF_W])
    return K.ray_circle(ox, oy, dx, dy, tg[0], tg[1], tiers[ti, TIER_HALF_L])


@njit(cache=True)
def cast_fan(
    ox: float,
    oy: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    max_t: float,
    S: StaticScene,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    tg: np.ndarray,
    T: TargetShape,
    dist: np.ndarray,
    mat: np.ndarray,
) -> None:
    """Nearest hit (distance m, material) of every ray of a fan from (ox, oy) with unit directions
    (dxs[j], dys[j]) against the static scene, one env's moving obstacles and, if ``T.lidar_tier >= 0``, the target
    tier ``T.lidar_tier``. Primitive-major loops: what depends on the primitive and the origin alone is computed once
    per fan, and the loop over rays vectorizes."""
    for j in range(dxs.shape[0]):
        dist[j] = INF
        mat[j] = -1
    _fan_boxes(ox, oy, dxs, dys, S.boxes, dist, mat)
    _fan_boxes(ox, oy, dxs, dys, dboxes, dist, mat)
    _fan_circles(ox, oy, dxs, dys, S.circles, dist, mat)
    _fan_circles(ox, oy, dxs, dys, dcircles, dist, mat)
    _fan_segments(ox, oy, dxs, dys, S.segs, dist, mat)
    if T.lidar_tier >= 0:
        _fan_target(ox, oy, dxs, dys, tg, T, dist, mat)
    if S.grid.shape[0] > 0:
        _fan_grid(ox, oy, dxs, dys, max_t, S.grid, S.gmeta, dist, mat)


@njit(cache=True, inline="always")
def _fan_boxes(
    ox: float, oy: float, dxs: np.ndarray, dys: np.ndarray, boxes: np.ndarray, dist: np.ndarray, mat: np.ndarray
) -> None:
    """The fan against boxes (B, 7) (``BOX_*`` columns)."""
    for b in range(boxes.shape[0]):
        _fan_box(
            ox,
            oy,
            dxs,
            dys,
            boxes[b, BOX_X],
            boxes[b, BOX_Y],
            boxes[b, BOX_COS],
            boxes[b, BOX_SIN],
            boxes[b, BOX_HALF_L],
            boxes[b, BOX_HALF_W],
            int(boxes[b, BOX_MAT]),
            dist,
            mat,
        )


@njit(cache=True, inline="always")
def _fan_circles(
    ox: float, oy: float, dxs: np.ndarray, dys: np.ndarray, circles: np.ndarray, dist: np.ndarray, mat: np.ndarray
) -> None:
    """The fan against circles (C, 4) (``CIRCLE_*`` columns)."""
    for c in range(circles.shape[0]):
        _fan_circle(
            ox,
            oy,
            dxs,
            dys,
            circles[c, CIRCLE_X],
            circles[c, CIRCLE_Y],
            circles[c, CIRCLE_R],
            int(circles[c, CIRCLE_MAT]),
            dist,
            mat,
        )


@njit(cache=True, inline="always")
def _fan_segments(
    ox: float, oy: float, dxs: np.ndarray, dys: np.ndarray, segs: np.ndarray, dist: np.ndarray, mat: np.ndarray
) -> None:
    """The fan against thin wall segments (S, 5): x0, y0, x1, y1, material."""
    for q in range(segs.shape[0]):
        x0 = segs[q, 0]
        y0 = segs[q, 1]
        ex = segs[q, 2] - x0
        ey = segs[q, 3] - y0
        wx = x0 - ox
        wy = y0 - oy
        m = int(segs[q, 4])
        for j in range(dxs.shape[0]):
            den = dxs[j] * ey - dys[j] * ex
            if abs(den) < 1e-15:
                continue
            t = (wx * ey - wy * ex) / den
            u = (wx * dys[j] - wy * dxs[j]) / den
            if t >= 0.0 and 0.0 <= u <= 1.0 and t < dist[j]:
                dist[j] = t
                mat[j] = m


@njit(cache=True, inline="always")
def _fan_target(
    ox: float,
    oy: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    tg: np.ndarray,
    T: TargetShape,
    dist: np.ndarray,
    mat: np.ndarray,
) -> None:
    """The fan against the target's tier ``T.lidar_tier`` (a box or a disc) at ``tg`` = [x, y, cos, sin]."""
    tiers = T.tiers
    ti = T.lidar_tier
    if tiers[ti, TIER_SHAPE] == SHAPE_BOX:
        _fan_box(
            ox,
            oy,
            dxs,
            dys,
            tg[0],
            tg[1],
            tg[2],
            tg[3],
            tiers[ti, TIER_HALF_L],
            tiers[ti, TIER_HALF_W],
            T.material,
            dist,
            mat,
        )
    else:
        _fan_circle(ox, oy, dxs, dys, tg[0], tg[1], tiers[ti, TIER_HALF_L], T.material, dist, mat)


@njit(cache=True, inline="always")
def _fan_grid(
    ox: float,
    oy: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    max_t: float,
    grid: np.ndarray,
    gmeta: np.ndarray,
    dist: np.ndarray,
    mat: np.ndarray,
) -> None:
    """The fan against the occupancy grid, each ray marched only as far as its nearest hit so far (or ``max_t``)."""
    gm = int(gmeta[GRID_MAT])
    for j in range(dxs.shape[0]):
        t = K.ray_grid(ox, oy, dxs[j], dys[j], min(dist[j], max_t), grid, gmeta)
        if t < dist[j]:
            dist[j] = t
            mat[j] = gm


@njit(cache=True, inline="always")
def _fan_box(
    ox: float,
    oy: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    cx: float,
    cy: float,
    co: float,
    si: float,
    hl: float,
    hw: float,
    m: int,
    dist: np.ndarray,
    mat: np.ndarray,
) -> None:
    px = ox - cx
    py = oy - cy
    lx = co * px + si * py
    ly = -si * px + co * py
    inside = abs(lx) <= hl and abs(ly) <= hw
    for j in range(dxs.shape[0]):
        if inside:
            if dist[j] > 0.0:
                dist[j] = 0.0
                mat[j] = m
            continue
        ldx = co * dxs[j] + si * dys[j]
        ldy = -si * dxs[j] + co * dys[j]
        tmin = 0.0
        tmax = INF
        if abs(ldx) < 1e-15:
            if lx < -hl or lx > hl:
                continue
        else:
            inv = 1.0 / ldx
            t1 = (-hl - lx) * inv
            t2 = (hl - lx) * inv
            tmin = max(tmin, min(t1, t2))
            tmax = min(tmax, max(t1, t2))
        if abs(ldy) < 1e-15:
            if ly < -hw or ly > hw:
                continue
        else:
            inv = 1.0 / ldy
            t1 = (-hw - ly) * inv
            t2 = (hw - ly) * inv
            tmin = max(tmin, min(t1, t2))
            tmax = min(tmax, max(t1, t2))
        if tmin <= tmax and tmin < dist[j]:
            dist[j] = tmin
            mat[j] = m


@njit(cache=True, inline="always")
def _fan_circle(
    ox: float,
    oy: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    cx: float,
    cy: float,
    r: float,
    m: int,
    dist: np.ndarray,
    mat: np.ndarray,
) -> None:
    fx = ox - cx
    fy = oy - cy
    c = fx * fx + fy * fy - r * r
    for j in range(dxs.shape[0]):
        if c <= 0.0:
            if dist[j] > 0.0:
                dist[j] = 0.0
                mat[j] = m
            continue
        b = fx * dxs[j] + fy * dys[j]
        disc = b * b - c
        if b < 0.0 and disc >= 0.0:
            t = -b - math.sqrt(disc)
            if t < dist[j]:
                dist[j] = t
                mat[j] = m


@njit(cache=True, inline="always")
def fan_directions(th: float, ca: np.ndarray, sa: np.ndarray, dxs: np.ndarray, dys: np.ndarray) -> None:
    """Unit directions of rays at angles a_j (given as cos, sin) relative to heading ``th``."""
    ct = math.cos(th)
    st = math.sin(th)
    for j in range(ca.shape[0]):
        dxs[j] = ct * ca[j] - st * sa[j]
        dys[j] = st * ca[j] + ct * sa[j]


@njit(cache=True)
def cast_ray(
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    max_t: float,
    S: StaticScene,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    tg: np.ndarray,
    T: TargetShape,
) -> tuple[float, int]:
    """Nearest hit (distance m, material) of one ray (see :func:`cast_fan`)."""
    best, mat = K.cast_static(ox, oy, dx, dy, max_t, S.boxes, S.circles, S.segs, S.grid, S.gmeta)
    best, mat = K.cast_dynamic(ox, oy, dx, dy, dboxes, dcircles, best, mat)
    if T.lidar_tier >= 0:
        t = ray_tier(ox, oy, dx, dy, tg, T.tiers, T.lidar_tier)
        if t < best:
            best = t
            mat = T.material
    return best, mat
