"""How firmly a match pins a pose down: the spread of the poses that score nearly as well as the best one.

A scan of a corridor matches as well slid along the corridor as where it was taken; a loop closure measured
there knows the pose across the corridor, not along it. Karto computes a match's covariance this way (the
poses within a margin of the best response, weighted by their response); here it gives each loop closure's
constraint its own principal axes, so that the graph takes from the loop what the match knows and leaves the
rest to the drive. Poses are map frame (m, rad), fields are likelihood fields of :class:`scan.Field`.
"""

from __future__ import annotations

import math

import numpy as np


def response_grid(
    points: np.ndarray, values: np.ndarray, ox: float, oy: float, res: float, pose: np.ndarray, half_cells: int
) -> np.ndarray:
    """(2h+1, 2h+1), h = ``half_cells``: the mean field value at the cells of ``points`` (sensor frame) for the
    pose ``pose`` shifted by (dx, dy) whole cells of ``res`` (m), row dy, column dx, both from -h; the yaw is
    ``pose``'s. Points off the field score 0 (as in :func:`bnb.branch_and_bound`)."""
    n = points.shape[0]
    side = 2 * half_cells + 1
    if n == 0:
        return np.zeros((side, side))
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    px = pose[0] + c * points[:, 0] - s * points[:, 1]
    py = pose[1] + s * points[:, 0] + c * points[:, 1]
    cj = np.floor((px - ox) / res).astype(np.int64)
    ci = np.floor((py - oy) / res).astype(np.int64)
    d = np.arange(-half_cells, half_cells + 1)
    ii = ci[None, None, :] + d[:, None, None]
    jj = cj[None, None, :] + d[None, :, None]
    h, w = values.shape
    inside = (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w)
    got = values[np.clip(ii, 0, h - 1), np.clip(jj, 0, w - 1)] * inside
    out: np.ndarray = got.sum(axis=2) / n
    return out


def match_spread(grid: np.ndarray, res: float, drop: float) -> tuple[np.ndarray, bool]:
    """(2, 2) the covariance (m^2, map frame axes) about the grid's centre of the offsets whose response is
    within ``drop`` of the grid's best, weighted by response (Karto's positional covariance of a match), and
    whether those offsets stay inside the grid (False: they reach its edge, so the spread is wider than it
    measured: a ridge that runs on)."""
    half = grid.shape[0] // 2
    d = np.arange(-half, half + 1) * res
    dx, dy = np.meshgrid(d, d)
    near = grid >= grid.max() - drop
    wgt = np.where(near, grid, 0.0)
    total = float(wgt.sum())
    if total <= 0.0:
        return np.zeros((2, 2)), True
    sxx = float((wgt * dx * dx).sum()) / total
    syy = float((wgt * dy * dy).sum()) / total
    sxy = float((wgt * dx * dy).sum()) / total
    inside = not (near[0].any() or near[-1].any() or near[:, 0].any() or near[:, -1].any())
    return np.array([[sxx, sxy], [sxy, syy]]), inside


def principal_sigmas(cov: np.ndarray, floor_m: float, frame_yaw: float) -> tuple[float, float, float]:
    """The standard deviations (m) along the principal axes of ``cov`` (2x2, map frame) plus ``floor_m`` in
    quadrature, the larger first, and the first axis's direction (rad) in a frame at yaw ``frame_yaw``
    (wrapped to [-pi/2, pi/2): an axis, not a heading)."""
    vals, vecs = np.linalg.eigh(cov)
    big = int(np.argmax(vals))
    s_big = math.sqrt(max(float(vals[big]), 0.0) + floor_m**2)
    s_small = math.sqrt(max(float(vals[1 - big]), 0.0) + floor_m**2)
    phi = math.atan2(float(vecs[1, big]), float(vecs[0, big])) - frame_yaw
    phi = (phi + math.pi / 2) % math.pi - math.pi / 2
    return s_big, s_small, phi
