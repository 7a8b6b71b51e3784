"""The camera (numba): where the target appears in the image (its columns and box) and the rendered RGB frame, by
the same ray casts as the LiDAR. A pinhole camera at the robot's camera mount, level, looking along the heading."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim import kernels as K
from hybridnav.sim.arrays import StaticScene, TargetShape
from hybridnav.sim.layout import (
    FLOOR_RGB,
    SKY_RGB,
    TIER_HALF_L,
    TIER_HALF_W,
    TIER_Z0,
    TIER_Z1,
)
from hybridnav.sim.rays import cast_fan, fan_directions, ray_tier

INF = np.inf


@njit(cache=True, inline="always")
def row_span(z: float, lo: float, hi: float, cam_h: float, f: float, cy: float, height: int) -> tuple[int, int]:
    """Pixel rows [r0, r1] (inclusive, r0 > r1 when empty) whose centres see heights lo..hi (m) at depth z."""
    y_top = cy - (hi - cam_h) * f / z
    y_bot = cy - (lo - cam_h) * f / z
    r0 = int(math.ceil(y_top - 0.5))
    r1 = int(math.floor(y_bot - 0.5))
    if r0 < 0:
        r0 = 0
    if r1 > height - 1:
        r1 = height - 1
    return r0, r1


@njit(cache=True)
def target_rows(
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    cphi: float,
    occ: float,
    f: float,
    cy: float,
    cam_h: float,
    height: int,
    tg: np.ndarray,
    tiers: np.ndarray,
) -> tuple[int, int]:
    """Rows [r0, r1] of the target in one camera column (ray (dx, dy), cos of its angle to the optical axis
    ``cphi``) in front of the nearest occluder at ``occ`` m; r0 > r1 when the target is not seen there."""
    r0 = height
    r1 = -1
    for ti in range(tiers.shape[0]):
        d = ray_tier(ox, oy, dx, dy, tg, tiers, ti)
        if d < occ and d > 1e-9:
            a0, a1 = row_span(d * cphi, tiers[ti, TIER_Z0], tiers[ti, TIER_Z1], cam_h, f, cy, height)
            if a0 <= a1:
                r0 = min(r0, a0)
                r1 = max(r1, a1)
    return r0, r1


@njit(cache=True)
def target_box_in_image(
    pose: np.ndarray,
    width: int,
    height: int,
    f: float,
    cam_h: float,
    S: StaticScene,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    tg: np.ndarray,
    T: TargetShape,
) -> tuple[int, int, int, int]:
    """Ground-truth pixel box (left, top, right, bottom), inclusive, of the visible target; left = -1 when
    none of it is visible. Casts only the columns that the target's angular extent covers."""
    cx = width / 2.0
    cy = height / 2.0
    dxt = tg[0] - pose[0]
    dyt = tg[1] - pose[1]
    dist = math.hypot(dxt, dyt)
    tiers = T.tiers
    rad = 0.0
    for ti in range(tiers.shape[0]):
        rad = max(rad, math.hypot(tiers[ti, TIER_HALF_L], tiers[ti, TIER_HALF_W]))
    if dist <= rad:
        spread = math.pi
    else:
        spread = math.asin(rad / dist)
    bearing = K.wrap_angle(math.atan2(dyt, dxt) - pose[2])
    lo = bearing - spread
    hi = bearing + spread
    half = math.atan(cx / f)
    if hi < -half or lo > half:
        return -1, -1, -1, -1
    # columns whose centre angle lies in [lo, hi]: phi(c) = atan((cx - (c + .5)) / f) decreases with c
    if hi >= half:
        c_lo = 0
    else:
        c_lo = max(0, int(math.floor(cx - f * math.tan(hi) - 0.5)))
    if lo <= -half:
        c_hi = width - 1
    else:
        c_hi = min(width - 1, int(math.ceil(cx - f * math.tan(lo) - 0.5)))
    n = c_hi - c_lo + 1
    if n <= 0:
        return -1, -1, -1, -1
    ca = np.empty(n)
    sa = np.empty(n)
    for q in range(n):
        phi = math.atan((cx - (c_lo + q + 0.5)) / f)
        ca[q] = math.cos(phi)
        sa[q] = math.sin(phi)
    dxs = np.empty(n)
    dys = np.empty(n)
    occ = np.empty(n)
    mat = np.empty(n, dtype=np.int64)
    fan_directions(pose[2], ca, sa, dxs, dys)
    cast_fan(pose[0], pose[1], dxs, dys, INF, S, dboxes, dcircles, tg, TargetShape(tiers, -1, T.material), occ, mat)
    left = -1
    right = -1
    top = height
    bottom = -1
    for q in range(n):
        r0, r1 = target_rows(pose[0], pose[1], dxs[q], dys[q], ca[q], occ[q], f, cy, cam_h, height, tg, tiers)
        if r0 <= r1:
            if left < 0:
                left = c_lo + q
            right = c_lo + q
            top = min(top, r0)
            bottom = max(bottom, r1)
    if left < 0:
        return -1, -1, -1, -1
    return left, top, right, bottom


@njit(cache=True)
def render_frame(
    pose: np.ndarray,
    f: float,
    cam_h: float,
    wall_h: float,
    S: StaticScene,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    tg: np.ndarray,
    T: TargetShape,
    palette: np.ndarray,
    out: np.ndarray,
) -> None:
    """Render one RGB frame (H, W, 3) uint8 by casting one ray per column: ceiling, floor, walls and
    obstacles shaded by distance, and the target's tiers drawn over what lies behind them.

    Per column first (ray casts, the row spans of the nearest solid and of each target tier), then the pixels
    row by row in memory order."""
    height = out.shape[0]
    width = out.shape[1]
    cx = width / 2.0
    cy = height / 2.0
    tiers = T.tiers
    nt = tiers.shape[0]
    tm = T.material
    ca = np.empty(width)
    sa = np.empty(width)
    for c in range(width):
        phi = math.atan((cx - (c + 0.5)) / f)
        ca[c] = math.cos(phi)
        sa[c] = math.sin(phi)
    dxs = np.empty(width)
    dys = np.empty(width)
    occs = np.empty(width)
    mats = np.empty(width, dtype=np.int64)
    fan_directions(pose[2], ca, sa, dxs, dys)
    cast_fan(pose[0], pose[1], dxs, dys, INF, S, dboxes, dcircles, tg, TargetShape(tiers, -1, T.material), occs, mats)
    wall_r0 = np.full(width, height, dtype=np.int64)
    wall_r1 = np.full(width, -1, dtype=np.int64)
    wall_rgb = np.zeros((width, 3), dtype=np.uint8)
    # target tiers per column, stored far to near: rows and colour
    t_r0 = np.full((nt, width), height, dtype=np.int64)
    t_r1 = np.full((nt, width), -1, dtype=np.int64)
    t_rgb = np.zeros((nt, width, 3), dtype=np.uint8)
    tdist = np.empty(nt)
    any_target = False
    for c in range(width):
        occ = occs[c]
        if occ < INF and mats[c] >= 0:
            r0, r1 = row_span(occ * ca[c], 0.0, wall_h, cam_h, f, cy, height)
            wall_r0[c] = r0
            wall_r1[c] = r1
            s = max(0.3, 1.0 / (1.0 + 0.12 * occ))
            for ch in range(3):
                wall_rgb[c, ch] = int(palette[mats[c], ch] * s)
        for ti in range(nt):
            tdist[ti] = ray_tier(pose[0], pose[1], dxs[c], dys[c], tg, tiers, ti)
        order = np.argsort(-tdist)
        for q in range(nt):
            ti = order[q]
            d = tdist[ti]
            if d < occ and d > 1e-9:
                r0, r1 = row_span(d * ca[c], tiers[ti, TIER_Z0], tiers[ti, TIER_Z1], cam_h, f, cy, height)
                if r0 <= r1:
                    any_target = True
                    t_r0[q, c] = r0
                    t_r1[q, c] = r1
                    s = max(0.3, 1.0 / (1.0 + 0.12 * d))
                    for ch in range(3):
                        t_rgb[q, c, ch] = int(palette[tm, ch] * s)
    inv_cphi = np.empty(width)
    for c in range(width):
        inv_cphi[c] = 0.12 / ca[c]
    for r in range(height):
        yc = r + 0.5
        floor = yc > cy
        zf = cam_h * f / max(yc - cy, 1e-6)
        for c in range(width):
            if wall_r0[c] <= r <= wall_r1[c]:
                out[r, c, 0] = wall_rgb[c, 0]
                out[r, c, 1] = wall_rgb[c, 1]
                out[r, c, 2] = wall_rgb[c, 2]
            elif floor:
                s = max(0.35, 1.0 / (1.0 + zf * inv_cphi[c]))
                out[r, c, 0] = int(FLOOR_RGB[0] * s)
                out[r, c, 1] = int(FLOOR_RGB[1] * s)
                out[r, c, 2] = int(FLOOR_RGB[2] * s)
            else:
                out[r, c, 0] = SKY_RGB[0]
                out[r, c, 1] = SKY_RGB[1]
                out[r, c, 2] = SKY_RGB[2]
        if any_target:
            for q in range(nt):
                for c in range(width):
                    if t_r0[q, c] <= r <= t_r1[q, c]:
                        out[r, c, 0] = t_rgb[q, c, 0]
                        out[r, c, 1] = t_rgb[q, c, 1]
                        out[r, c, 2] = t_rgb[q, c, 2]
