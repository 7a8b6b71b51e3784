"""Frontiers of a live map: the cells it knows to be free beside the ones it has never observed, grouped, and the rays
that map free space."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Frontier:
    """A connected run of frontier cells: its cells (n, 2) [row, col], the reachable one nearest the robot by the
    wavefront and that distance (m)."""

    cells: np.ndarray
    goal: tuple[int, int]
    distance_m: float


def live_classes(probability: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A live map's cells as (free, occupied, unknown): never observed is unknown; observed is free where the
    misses outweigh the hits (probability below 0.5) and occupied otherwise (cautious: a wall seen by one or two
    keyframes is already an obstacle)."""
    unknown = np.isnan(probability)
    free = probability < 0.5  # NaN compares false: never observed is not free (no copy of the grid)
    return free, ~(unknown | free), unknown


def find_frontiers(
    cost: np.ndarray,
    free: np.ndarray,
    unknown: np.ndarray,
    robot: tuple[int, int],
    res: float,
    min_cells: int,
    goal_cost: int = 128,
    excluded: np.ndarray | None = None,
) -> list[Frontier]:
    """The frontier clusters of a map (free cells with a never-observed 4-neighbour, 8-connected into clusters of
    at least ``min_cells``) that the robot at cell ``robot`` [row, col] can reach on ``cost`` (the built map's
    costmap: passable below INSCRIBED), nearest first by the wavefront distance (m). A cluster's goal is its
    nearest cell of cost below ``goal_cost`` where it has one (not against a wall), else its nearest cell; never a
    cell of ``excluded`` (frontiers reached or given up on before)."""
    from hybridnav.geometry import label8
    from hybridnav.planning.wavefront import UNREACHABLE, wavefront

    h, w = free.shape
    unk = np.pad(unknown, 1, constant_values=True)
    beside = unk[:-2, 1:-1] | unk[2:, 1:-1] | unk[1:-1, :-2] | unk[1:-1, 2:]
    front = free & beside
    if not front.any():
        return []
    dist = wavefront(cost, np.array([robot], np.int64), 0, h, 0, w)
    labels, _ = label8(front)
    # every frontier cell once, grouped by its cluster (one pass over the map, not one per cluster)
    allc = np.argwhere(labels > 0)
    labs = labels[allc[:, 0], allc[:, 1]]
    order = np.argsort(labs, kind="stable")
    allc, labs = allc[order], labs[order]
    bounds = np.flatnonzero(np.diff(labs)) + 1
    out = []
    for cells in np.split(allc, bounds):
        if cells.shape[0] < min_cells:
            continue
        d = dist[cells[:, 0], cells[:, 1]]
        if excluded is not None:
            d = np.where(excluded[cells[:, 0], cells[:, 1]], UNREACHABLE, d)
        # a goal clear of the walls where the cluster has one (cost below half the inscribed cost)
        clear = cost[cells[:, 0], cells[:, 1]] < goal_cost
        if clear.any():
            d = np.where(clear, d, UNREACHABLE)
        k = int(np.argmin(d))
        if d[k] >= UNREACHABLE:
            continue
        out.append(Frontier(cells, (int(cells[k, 0]), int(cells[k, 1])), float(d[k]) * res))
    out.sort(key=lambda f: f.distance_m)
    return out


def passable_seed(cost: np.ndarray, cell: tuple[int, int], radius_cells: int) -> tuple[int, int]:
    """``cell`` if passable, else the nearest passable cell within ``radius_cells`` (the robot's own cell can be in
    the inscribed zone of a wall the map has only just seen); ``cell`` itself when there is none."""
    from hybridnav.planning.costmap import INSCRIBED

    h, w = cost.shape
    r, c = cell
    if 0 <= r < h and 0 <= c < w and cost[r, c] < INSCRIBED:
        return cell
    best, best_d = cell, math.inf
    for dr in range(-radius_cells, radius_cells + 1):
        for dc in range(-radius_cells, radius_cells + 1):
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and cost[rr, cc] < INSCRIBED and dr * dr + dc * dc < best_d:
                best, best_d = (rr, cc), dr * dr + dc * dc
    return best


def free_ends(
    ranges: np.ndarray, angles: np.ndarray, max_range: float, length: float, mount: tuple[float, float]
) -> np.ndarray:
    """The ends (base frame) of the rays that returned nothing (no reading, or one at the LiDAR's range), at
    ``length`` from the LiDAR."""
    none = ~np.isfinite(ranges) | (ranges >= max_range)
    a = angles[none]
    return np.column_stack((mount[0] + length * np.cos(a), mount[1] + length * np.sin(a)))


def scan_points(ranges: np.ndarray, angles: np.ndarray, lo: float, hi: float, mount: tuple[float, float]) -> np.ndarray:
    ok = np.isfinite(ranges) & (ranges > lo) & (ranges < hi)
    r, a = ranges[ok], angles[ok]
    return np.column_stack((mount[0] + r * np.cos(a), mount[1] + r * np.sin(a)))


def excluded_cells(grid: Any, points: list[tuple[float, float]], radius_m: float) -> np.ndarray:
    """The cells of ``grid`` within ``radius_m`` of any of ``points`` (map frame, m)."""
    h, w = grid.probability.shape
    out = np.zeros((h, w), bool)
    res = grid.resolution
    rc = int(math.ceil(radius_m / res))
    for x, y in points:
        j, i = int((x - grid.origin[0]) / res), int((y - grid.origin[1]) / res)
        i0, i1, j0, j1 = max(0, i - rc), min(h, i + rc + 1), max(0, j - rc), min(w, j + rc + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        ii, jj = np.mgrid[i0:i1, j0:j1]
        out[i0:i1, j0:j1] |= np.hypot(ii - i, jj - j) * res <= radius_m
    return out


def on_frontier(grid: Any, frontiers: list[Frontier], xy: tuple[float, float], tol_m: float) -> bool:
    """Whether ``xy`` (map frame, m) is within ``tol_m`` of a cell of one of ``frontiers``."""
    if not frontiers:
        return False
    cells = np.concatenate([f.cells for f in frontiers])
    fx = grid.origin[0] + (cells[:, 1] + 0.5) * grid.resolution
    fy = grid.origin[1] + (cells[:, 0] + 0.5) * grid.resolution
    return bool(np.any(np.hypot(fx - xy[0], fy - xy[1]) < tol_m))


def cell_xy(grid: Any, cell: tuple[int, int]) -> tuple[float, float]:
    r, c = cell
    return (grid.origin[0] + (c + 0.5) * grid.resolution, grid.origin[1] + (r + 0.5) * grid.resolution)
