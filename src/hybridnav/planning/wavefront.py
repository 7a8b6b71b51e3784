"""The DWA's distance maps (as ROS's MapGrid): a wavefront over the local costmap from the global path's cells and from
the local goal, in cells."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.planning.costmap import INSCRIBED

SQRT2 = math.sqrt(2.0)


UNREACHABLE = 1e9


@njit(cache=True)
def wavefront(cost: np.ndarray, seeds: np.ndarray, j0: int, j1: int, i0: int, i1: int) -> np.ndarray:
    """Shortest-path distances (cells; 1 straight, sqrt 2 diagonal, no corner cutting past an impassable cell)
    from the seed cells (S, 2) [row, col] over the window [j0, j1) x [i0, i1) of passable cells (cost <
    INSCRIBED); UNREACHABLE elsewhere. Window-local array.

    By raster sweeps to the fixed point: a forward scan relaxes each cell from its four neighbours already
    scanned (west, north-west, north, north-east), a backward scan from the other four, until a pair of scans
    changes nothing; every edge's constraint then holds. The result is the same floats as Dijkstra's
    (:func:`hybridnav.planning.reference.wavefront_dijkstra`, the reference): with positive steps and IEEE
    addition, which is monotone, both give each cell the least, over all paths from a seed, of the path's step
    lengths added up from the seed. Sweeps need no heap, and a window settles in a few pairs of them."""
    h = j1 - j0
    w = i1 - i0
    dist = np.full((h + 2, w + 2), UNREACHABLE)  # with a border ring that stays impassable
    ok = np.zeros((h + 2, w + 2), dtype=np.bool_)
    for j in range(h):
        for i in range(w):
            ok[j + 1, i + 1] = cost[j + j0, i + i0] < INSCRIBED
    for s in range(seeds.shape[0]):
        j = seeds[s, 0] - j0
        i = seeds[s, 1] - i0
        if 0 <= j < h and 0 <= i < w and ok[j + 1, i + 1]:
            dist[j + 1, i + 1] = 0.0
    # a row is relaxed in a sweep only if it, or the row it reads from (the one scanned before it), changed since it
    # was last relaxed in that direction: otherwise every constraint that sweep checks still holds
    changed_at = np.zeros(h + 2, dtype=np.int64)  # the sweep in which each row last changed (0: the seeds)
    done_at = np.full((2, h + 2), -1, dtype=np.int64)  # the sweep in which each row was last relaxed, per direction
    sweep = 0
    changed = True
    while changed:
        changed = False
        for d, sign in enumerate((1, -1)):  # forward, then backward
            sweep += 1
            for jj in range(1, h + 1):
                j = jj if sign > 0 else h + 1 - jj
                jb = j - sign  # the row scanned before
                if changed_at[j] <= done_at[d, j] and changed_at[jb] <= done_at[d, j]:
                    continue
                done_at[d, j] = sweep
                row_changed = False
                for ii in range(1, w + 1):
                    i = ii if sign > 0 else w + 1 - ii
                    if not ok[j, i]:
                        continue
                    ib, ia = i - sign, i + sign  # the cells before / after
                    best = dist[j, i]
                    if ok[j, ib] and dist[j, ib] + 1.0 < best:
                        best = dist[j, ib] + 1.0
                    if ok[jb, i]:
                        if dist[jb, i] + 1.0 < best:
                            best = dist[jb, i] + 1.0
                        if ok[j, ib] and ok[jb, ib] and dist[jb, ib] + SQRT2 < best:
                            best = dist[jb, ib] + SQRT2
                        if ok[j, ia] and ok[jb, ia] and dist[jb, ia] + SQRT2 < best:
                            best = dist[jb, ia] + SQRT2
                    if best < dist[j, i]:
                        dist[j, i] = best
                        row_changed = True
                if row_changed:
                    changed_at[j] = sweep
                    changed = True
    return dist[1 : h + 1, 1 : w + 1].copy()


@njit(cache=True)
def local_maps(
    cost: np.ndarray, dense: np.ndarray, ox: float, oy: float, res: float, j0: int, j1: int, i0: int, i1: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """Wavefront maps over the window to the first run of path points (P, 2) inside it, and to its last point
    (the local goal); returns (path_map, goal_map, index of the local goal in ``dense``, -1 when none inside)."""
    n = dense.shape[0]
    first = -1
    last = -1
    for k in range(n):
        i = int(math.floor((dense[k, 0] - ox) / res))
        j = int(math.floor((dense[k, 1] - oy) / res))
        inside = j0 <= j < j1 and i0 <= i < i1
        if inside:
            if first < 0:
                first = k
            last = k
        elif first >= 0:
            break
    if first < 0:
        return np.empty((1, 1)), np.empty((1, 1)), -1
    seeds = np.empty((last - first + 1, 2), dtype=np.int64)
    for k in range(first, last + 1):
        seeds[k - first, 0] = int(math.floor((dense[k, 1] - oy) / res))
        seeds[k - first, 1] = int(math.floor((dense[k, 0] - ox) / res))
    path_map = wavefront(cost, seeds, j0, j1, i0, i1)
    goal_map = wavefront(cost, seeds[-1:], j0, j1, i0, i1)
    return path_map, goal_map, last
