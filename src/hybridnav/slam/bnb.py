"""Branch and bound for the wide searches (Cartographer's fast correlative matcher): a stack of max-pooled fields, and
the depth-first search over (x, y) cells at one or many yaws whose bound is a pooled level's score. Frames and units
as in :mod:`hybridnav.slam.kernels`; :mod:`hybridnav.slam.reference` holds the plain-Python versions."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim.kernels import wrap_angle


@njit(cache=True, nogil=True)
def max_pool_stack(field: np.ndarray, levels: int) -> np.ndarray:
    """(levels + 1, H, W): level h holds, at each cell, the maximum of the field over the 2^h x 2^h block of cells
    starting there (rows and columns upward), so that a level-h score bounds every offset inside its block."""
    h, w = field.shape
    out = np.zeros((levels + 1, h, w), np.float32)
    out[0] = field
    for lev in range(1, levels + 1):
        s = 1 << (lev - 1)
        for i in range(h):
            for j in range(w):
                m = out[lev - 1, i, j]
                if i + s < h:
                    m = max(m, out[lev - 1, i + s, j])
                    if j + s < w:
                        m = max(m, out[lev - 1, i + s, j + s])
                if j + s < w:
                    m = max(m, out[lev - 1, i, j + s])
                out[lev, i, j] = m
    return out


@njit(cache=True, nogil=True)
def _level_score(pool: np.ndarray, lev: int, ci: np.ndarray, cj: np.ndarray, di: int, dj: int) -> float:
    h, w = pool.shape[1], pool.shape[2]
    reach = (1 << lev) - 1
    acc = 0.0
    for k in range(ci.shape[0]):
        i = ci[k] + di
        j = cj[k] + dj
        # a block that starts below the grid but reaches into it: the block from the edge covers its inside part
        if -reach <= i < h and -reach <= j < w:
            acc += pool[lev, max(i, 0), max(j, 0)]
    return float(acc / max(ci.shape[0], 1))


@njit(cache=True, nogil=True)
def branch_and_bound(
    points: np.ndarray,
    pool: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    x0: float,
    y0: float,
    th0: float,
    half_cells: int,
    half_angle: float,
    angle_step: float,
    min_score: float,
    exclude: np.ndarray,
    exclude_m: float,
    exclude_rad: float,
) -> np.ndarray:
    """The exact best pose (mean level-0 value at the points' cells) over the grid of x, y in whole cells up to
    ``half_cells`` either way of (x0, y0) and yaw by ``angle_step`` up to ``half_angle`` either way of th0, by
    branch and bound on the max-pooled levels of :func:`max_pool_stack` (Cartographer's fast correlative
    matcher: the top level's blocks of every yaw in one list, best first, so that a good pose found early prunes
    the other yaws), leaving out the poses within ``exclude_m`` (x and y) and ``exclude_rad`` of a row of
    ``exclude`` (k, 3). Returns (x, y, yaw, score); the score stays -1 when no pose reaches ``min_score``."""
    na = int(round(half_angle / angle_step)) if angle_step > 0 else 0
    return branch_and_bound_yaws(
        points, pool, ox, oy, res, x0, y0, th0, half_cells, half_angle, angle_step, min_score, exclude, exclude_m,
        exclude_rad, 0, 1, 2 * na + 1,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def branch_and_bound_yaws(
    points: np.ndarray,
    pool: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    x0: float,
    y0: float,
    th0: float,
    half_cells: int,
    half_angle: float,
    angle_step: float,
    min_score: float,
    exclude: np.ndarray,
    exclude_m: float,
    exclude_rad: float,
    first_yaw: int,
    yaw_stride: int,
    yaw_count: int,
) -> np.ndarray:
    """:func:`branch_and_bound` over the yaws ``first_yaw``, ``first_yaw + yaw_stride``, ... (indices from the
    lowest yaw, below ``yaw_count``): two threads with strides 2 from 0 and 1 search the whole window between
    them."""
    n = points.shape[0]
    top = pool.shape[0] - 1
    best = np.array([x0, y0, th0, -1.0])
    best_score = min_score
    if n == 0:
        return best
    na = int(round(half_angle / angle_step)) if angle_step > 0 else 0
    nyaw = 2 * na + 1
    ci = np.empty((nyaw, n), np.int64)
    cj = np.empty((nyaw, n), np.int64)
    yaws = np.arange(first_yaw, min(yaw_count, nyaw), yaw_stride)
    for ya in yaws:
        th = float(th0 + (ya - na) * angle_step)
        c, s = math.cos(th), math.sin(th)
        for k in range(n):
            px = x0 + c * points[k, 0] - s * points[k, 1]
            py = y0 + s * points[k, 0] + c * points[k, 1]
            cj[ya, k] = int(math.floor((px - ox) / res))
            ci[ya, k] = int(math.floor((py - oy) / res))
    size = 1 << top
    per = len(range(-half_cells, half_cells + 1, size)) ** 2
    tops = np.empty((yaws.shape[0] * per, 4))
    q = 0
    for ya in yaws:
        for di in range(-half_cells, half_cells + 1, size):
            for dj in range(-half_cells, half_cells + 1, size):
                tops[q, 0] = _level_score(pool, top, ci[ya], cj[ya], di, dj)
                tops[q, 1] = ya
                tops[q, 2] = di
                tops[q, 3] = dj
                q += 1
    order = np.argsort(-tops[:, 0], kind="mergesort")
    # an explicit stack of (level, yaw index, di, dj, score)
    stack = np.empty((64 * (top + 1) + 64, 5))
    for oq in range(order.shape[0]):
        t = order[oq]
        if tops[t, 0] <= best_score:
            break  # the rest of the list bounds no better
        sp = 0
        stack[0, 0] = top
        stack[0, 1] = tops[t, 1]
        stack[0, 2] = tops[t, 2]
        stack[0, 3] = tops[t, 3]
        stack[0, 4] = tops[t, 0]
        sp = 1
        while sp > 0:
            sp -= 1
            lev = int(stack[sp, 0])
            a = int(stack[sp, 1])
            di = int(stack[sp, 2])
            dj = int(stack[sp, 3])
            sc = stack[sp, 4]
            if sc <= best_score:
                continue
            th = float(th0 + (a - na) * angle_step)
            if lev == 0:
                cx = x0 + dj * res
                cy = y0 + di * res
                banned = False
                for e in range(exclude.shape[0]):
                    da = wrap_angle(th - exclude[e, 2])
                    if (
                        abs(cx - exclude[e, 0]) <= exclude_m
                        and abs(cy - exclude[e, 1]) <= exclude_m
                        and abs(da) <= exclude_rad
                    ):
                        banned = True
                        break
                if banned:
                    continue
                best_score = sc
                best[0] = cx
                best[1] = cy
                best[2] = th
                best[3] = sc
                continue
            half = 1 << (lev - 1)
            kid_s = np.empty(4)
            kid_i = np.empty(4, np.int64)
            kid_j = np.empty(4, np.int64)
            nk = 0
            for u in range(2):
                for v in range(2):
                    ki = di + u * half
                    kj = dj + v * half
                    if ki > half_cells or kj > half_cells:
                        continue
                    kid_s[nk] = _level_score(pool, lev - 1, ci[a], cj[a], ki, kj)
                    kid_i[nk] = ki
                    kid_j[nk] = kj
                    nk += 1
            # pushed worst first, so that the best pops first
            for _ in range(nk):
                w = -1
                for z in range(nk):
                    if kid_s[z] > -2.0 and (w < 0 or kid_s[z] < kid_s[w]):
                        w = z
                ks = kid_s[w]
                kid_s[w] = -3.0
                if ks <= best_score:
                    continue
                if sp >= stack.shape[0]:
                    grown = np.empty((stack.shape[0] * 2, 5))
                    grown[:sp] = stack[:sp]
                    stack = grown
                stack[sp, 0] = lev - 1
                stack[sp, 1] = a
                stack[sp, 2] = kid_i[w]
                stack[sp, 3] = kid_j[w]
                stack[sp, 4] = ks
                sp += 1
    return best
