"""Slow, obvious references of the scan matcher's kernels (:mod:`hybridnav.slam.kernels`) in plain Python, one
cell, one pose and one ray at a time: the tests hold the compiled kernels equal to them. Same frames and units."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from hybridnav.geometry import wrap_angle


def splat_field_reference(
    points: np.ndarray, ox: float, oy: float, res: float, h: int, w: int, sigma: float
) -> np.ndarray:
    """Every cell against every point: max exp(-d^2 / (2 sigma^2)) within 3 sigma of the cell's centre."""
    out = np.zeros((h, w), np.float32)
    for i in range(h):
        cy = oy + (i + 0.5) * res
        for j in range(w):
            cx = ox + (j + 0.5) * res
            best = 0.0
            for px, py in points:
                d2 = (cx - px) ** 2 + (cy - py) ** 2
                if d2 <= 9.0 * sigma * sigma:
                    best = max(best, math.exp(-d2 / (2.0 * sigma * sigma)))
            out[i, j] = best
    return out


def cell_score_reference(points: np.ndarray, field: np.ndarray, ox: float, oy: float, res: float, pose: tuple) -> float:
    """The mean field value at the cells of ``points`` (sensor frame) placed at ``pose``; 0 outside the field."""
    h, w = field.shape
    c, s = math.cos(pose[2]), math.sin(pose[2])
    acc = 0.0
    for lx, ly in points:
        j = math.floor((pose[0] + c * lx - s * ly - ox) / res)
        i = math.floor((pose[1] + s * lx + c * ly - oy) / res)
        if 0 <= i < h and 0 <= j < w:
            acc += float(field[i, j])
    return acc / max(len(points), 1)


def _window(
    guess: tuple[float, float, float],
    res: float,
    half_cells: int,
    step_cells: int,
    half_angle: float,
    angle_step: float,
) -> Iterator[tuple[tuple[float, float, float], int, int, int]]:
    """Every pose of a search window, with its cell offsets (di, dj) and angle index."""
    x0, y0, th0 = guess
    na = round(half_angle / angle_step) if angle_step > 0 else 0
    for ia in range(-na, na + 1):
        for di in range(-half_cells, half_cells + 1, step_cells):
            for dj in range(-half_cells, half_cells + 1, step_cells):
                yield (x0 + dj * res, y0 + di * res, th0 + ia * angle_step), di, dj, ia


def correlative_search_reference(
    points: np.ndarray,
    field: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    guess: tuple[float, float, float],
    half_cells: int,
    step_cells: int,
    half_angle: float,
    angle_step: float,
    penalties: tuple[float, float, float, float],
) -> tuple[float, float, float, float]:
    """Every pose of the search grid scored on its own (same penalty): (x, y, yaw, penalized response)."""
    best = (*guess, -1.0)
    for pose, di, dj, ia in _window(guess, res, half_cells, step_cells, half_angle, angle_step):
        raw = cell_score_reference(points, field, ox, oy, res, pose)
        if penalties[0] > 0 and penalties[1] > 0:
            d2 = (di * res) ** 2 + (dj * res) ** 2
            pd = max(penalties[2], 1.0 - 0.2 * d2 / penalties[0])
            pa = max(penalties[3], 1.0 - 0.2 * (ia * angle_step) ** 2 / penalties[1])
            raw *= pd * pa
        if raw > best[3]:
            best = (*pose, raw)
    return best


def exhaustive_search_reference(
    points: np.ndarray,
    field: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    guess: tuple[float, float, float],
    half_cells: int,
    half_angle: float,
    angle_step: float,
    exclude: tuple[tuple[float, float, float], ...] = (),
    exclude_m: float = 0.0,
    exclude_rad: float = 0.0,
) -> float:
    """The best score over every whole-cell offset and angle of the window, bar the poses near ``exclude``'s (what
    branch and bound must find)."""
    best = -1.0
    for (x, y, th), _, _, _ in _window(guess, res, half_cells, 1, half_angle, angle_step):
        near = [
            abs(x - ex) <= exclude_m and abs(y - ey) <= exclude_m and abs(wrap_angle(th - eth)) <= exclude_rad
            for ex, ey, eth in exclude
        ]
        if not any(near):
            best = max(best, cell_score_reference(points, field, ox, oy, res, (x, y, th)))
    return best


def interpolate_reference(field: np.ndarray, ox: float, oy: float, res: float, x: float, y: float) -> float:
    """The bilinear interpolation between the four cell centres around (x, y); 0 where one of them is outside."""
    u = (x - ox) / res - 0.5
    v = (y - oy) / res - 0.5
    j0, i0 = math.floor(u), math.floor(v)
    if i0 < 0 or j0 < 0 or i0 + 1 >= field.shape[0] or j0 + 1 >= field.shape[1]:
        return 0.0
    total = 0.0
    for i, wi in ((i0, 1 - (v - i0)), (i0 + 1, v - i0)):
        for j, wj in ((j0, 1 - (u - j0)), (j0 + 1, u - j0)):
            total += wi * wj * float(field[i, j])
    return total


def cast_log_odds_reference(
    shape: tuple[int, int],
    ox: float,
    oy: float,
    res: float,
    origin: tuple[float, float],
    end: tuple[float, float],
    hit: bool,
) -> dict[tuple[int, int], str]:
    """The cells one ray touches, by sampling it densely (a cell the line crosses): ``miss`` on the way, ``hit``
    (or ``miss``) at the end cell. Bresenham's walk may step past a corner the dense line only grazes, so the tests
    compare the two up to such corner cells."""
    h, w = shape
    j0, i0 = math.floor((origin[0] - ox) / res), math.floor((origin[1] - oy) / res)
    j1, i1 = math.floor((end[0] - ox) / res), math.floor((end[1] - oy) / res)
    cells: dict[tuple[int, int], str] = {}
    n = 4 * (abs(j1 - j0) + abs(i1 - i0)) + 1
    for k in range(n + 1):
        t = k / n
        # the line between the two cells' centres, as Bresenham's walk runs
        j = math.floor(j0 + 0.5 + t * (j1 - j0))
        i = math.floor(i0 + 0.5 + t * (i1 - i0))
        if (i, j) != (i1, j1) and 0 <= i < h and 0 <= j < w:
            cells[(i, j)] = "miss"
    if 0 <= i1 < h and 0 <= j1 < w:
        cells[(i1, j1)] = "hit" if hit else "miss"
    return cells
