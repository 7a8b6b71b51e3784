"""What the mapper matches with: the SE(2) pose algebra, filters and surfaces of a scan's returns, likelihood
fields, and branch and bound on two threads.

Poses are (x, y, yaw) in m and rad; a scan's returns are (n, 2) in its sensor frame (m); fields are in the map
frame. Used by :mod:`hybridnav.slam.mapper`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hybridnav.geometry import rotate, transform
from hybridnav.slam import bnb
from hybridnav.slam import kernels as K


class Surfaced(Protocol):
    """A scan that gives its surface under a configuration: the returns with the wall between neighbours filled
    in and their unit normals (sensor frame), as :class:`mapper.Keyframe` does."""

    def surface(self, config: Any) -> tuple[np.ndarray, np.ndarray]: ...


def farthest_return(points: np.ndarray) -> float:
    """How far the farthest of ``points`` (sensor frame) is (m; 1 for none)."""
    return float(np.hypot(points[:, 0], points[:, 1]).max()) if points.shape[0] else 1.0


def yaw_step(res: float, reach: float) -> float:
    """The yaw step (rad) that moves a point ``reach`` (m) away by at most one cell of ``res`` (m)."""
    return max(math.acos(max(-1.0, 1.0 - res**2 / (2.0 * max(reach, 1.0) ** 2))), 1e-3)


_BNB_POOL: Any = None


def branch_and_bound_2(points: np.ndarray, pool: np.ndarray, fld: Field, guess: np.ndarray, half_cells: int,
                       half_angle: float, angle_step: float, min_score: float) -> np.ndarray:  # fmt: skip
    """:func:`bnb.branch_and_bound` (no exclusion) on two threads, each over every other yaw: the same
    optimum (the better of the two halves' exact bests; a tie goes to the even yaws)."""
    global _BNB_POOL
    if _BNB_POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _BNB_POOL = ThreadPoolExecutor(1, thread_name_prefix="hybridnav-bnb")
    na = int(round(half_angle / angle_step)) if angle_step > 0 else 0
    args = (points, pool, fld.ox, fld.oy, fld.res, float(guess[0]), float(guess[1]), float(guess[2]), half_cells,
            half_angle, angle_step, min_score, NO_EXCLUSION, 0.0, 0.0)  # fmt: skip
    odd = _BNB_POOL.submit(bnb.branch_and_bound_yaws, *args, 1, 2, 2 * na + 1)
    even = bnb.branch_and_bound_yaws(*args, 0, 2, 2 * na + 1)
    other = odd.result()
    out: np.ndarray = even if even[3] >= other[3] else other
    return out


#: no pose left out of a branch-and-bound search
NO_EXCLUSION = np.zeros((0, 3))


def voxel_indices(points: np.ndarray, size: float) -> np.ndarray:
    """The indices (in order) of the first of ``points`` in each ``size`` x ``size`` cell."""
    if points.shape[0] == 0:
        return np.zeros(0, np.int64)
    keys = np.floor(points / size).astype(np.int64)
    _, idx = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return np.sort(idx)


def voxel_filter(points: np.ndarray, size: float) -> np.ndarray:
    """One point per ``size`` x ``size`` cell (the first), so that near walls do not outweigh far ones."""
    if points.shape[0] == 0:
        return points
    kept: np.ndarray = points[voxel_indices(points, size)]
    return kept


def adaptive_voxel_filter(points: np.ndarray, min_size: float, target: int, max_size: float = 1.0) -> np.ndarray:
    """``points`` thinned by the largest voxel between ``min_size`` and ``max_size`` (m) that keeps at least
    ``target`` of them (bisection on the size; Cartographer's adaptive voxel filter); ``target`` 0: by
    ``min_size``."""
    fine = voxel_filter(points, min_size)
    if target <= 0 or fine.shape[0] <= target:
        return fine
    coarse = voxel_filter(points, max_size)
    if coarse.shape[0] >= target:
        return coarse
    lo, hi = min_size, max_size
    kept = fine
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        trial = voxel_filter(points, mid)
        if trial.shape[0] >= target:
            lo, kept = mid, trial
        else:
            hi = mid
    return kept


def scan_normals(points: np.ndarray, max_gap_m: float) -> np.ndarray:
    """Unit normals (n, 2) of ``points`` in scan order, from the line through each point's neighbours closer than
    ``max_gap_m`` (one side when the other is far); zero where both are far."""
    n = points.shape[0]
    out = np.zeros((n, 2))
    if n < 2:
        return out
    d = np.hypot(*(points[1:] - points[:-1]).T)
    near_next = np.concatenate((d < max_gap_m, [False]))
    near_prev = np.concatenate(([False], d < max_gap_m))
    nxt = np.where(near_next[:, None], np.concatenate((points[1:], points[-1:])), points)
    prv = np.where(near_prev[:, None], np.concatenate((points[:1], points[:-1])), points)
    t = nxt - prv
    norm = np.hypot(t[:, 0], t[:, 1])
    ok = norm > 1e-9
    out[ok, 0] = -t[ok, 1] / norm[ok]
    out[ok, 1] = t[ok, 0] / norm[ok]
    return out


def densify_scan(
    points: np.ndarray, normals: np.ndarray, max_gap_m: float, step_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """``points`` (in scan order) with points added every ``step_m`` between neighbours closer than
    ``max_gap_m`` (the surface between two returns of one wall, so that a field smeared around them has no
    ripples between beams), and the normals: the given ones, and each added point's segment's."""
    if points.shape[0] < 2:
        return points, normals
    a, b = points[:-1], points[1:]
    gap = np.hypot(*(b - a).T)
    n = np.where(gap < max_gap_m, np.floor(gap / step_m).astype(np.int64), 0)
    if not n.any():
        return points, normals
    seg = np.repeat(np.arange(a.shape[0]), n)
    k = np.arange(seg.shape[0]) - np.repeat(np.cumsum(n) - n, n)
    t = (k + 1) / (n[seg] + 1)
    d = b[seg] - a[seg]
    extra = a[seg] + d * t[:, None]
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    extra_n = np.column_stack((-d[:, 1] / length, d[:, 0] / length))
    return np.concatenate((points, extra)), np.concatenate((normals, extra_n))


# ---------------------------------------------------------------- fields


@dataclass(frozen=True)
class Field:
    """A likelihood field: values (H, W) and the map-frame corner of cell (0, 0) (m) at ``res`` (m)."""

    values: np.ndarray
    ox: float
    oy: float
    res: float
    #: the points (map frame) and their unit normals that ICP refines against, and each cell's nearest point
    ref: np.ndarray | None = None
    normals: np.ndarray | None = None
    nearest: np.ndarray | None = None

    @staticmethod
    def of(
        points: np.ndarray,
        res: float,
        sigma: float,
        around: np.ndarray | None = None,
        reach: float = 0.0,
        normals: np.ndarray | None = None,
        box: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Field:
        """The field of ``points`` (map frame), over their extent (cut to ``reach`` around ``around``, or to
        ``box``: its lower and upper corner, m); with ``normals``, also what ICP needs."""
        pad = 3.0 * sigma + 2 * res
        lo = points.min(axis=0) - pad if points.size else np.zeros(2)
        hi = points.max(axis=0) + pad if points.size else np.ones(2)
        if around is not None:
            lo = np.maximum(lo, around[:2] - reach)
            hi = np.minimum(hi, around[:2] + reach)
        if box is not None:
            lo = np.maximum(lo, box[0])
            hi = np.minimum(hi, box[1])
        hi = np.maximum(hi, lo + res)
        ox, oy = math.floor(lo[0] / res) * res, math.floor(lo[1] / res) * res
        w = int(math.ceil((hi[0] - ox) / res)) + 1
        h = int(math.ceil((hi[1] - oy) / res)) + 1
        values, nearest = K.distance_field(points, ox, oy, res, h, w, sigma)
        if normals is None:
            return Field(values, ox, oy, res)
        return Field(values, ox, oy, res, points, normals, nearest)

    @staticmethod
    def of_keyframes(
        kfs: Sequence[Surfaced],
        poses: list[np.ndarray],
        config: Any,
        res: float,
        sigma: float,
        around: np.ndarray | None = None,
        reach: float = 0.0,
        box: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Field:
        """The field of keyframes at ``poses``: smeared around their surfaces, with the surfaces' points and
        normals for ICP."""
        surfaces = [kf.surface(config) for kf in kfs]
        pts = np.concatenate([transform(sf[0], p) for sf, p in zip(surfaces, poses, strict=True)])
        nrm = np.concatenate([rotate(sf[1], p[2]) for sf, p in zip(surfaces, poses, strict=True)])
        if len(kfs) > 1:  # keyframes that saw the same wall: one of its points per half cell is enough
            keep = voxel_indices(pts, res / 2)
            pts, nrm = pts[keep], nrm[keep]
        return Field.of(pts, res, sigma, around, reach, nrm, box)


def search_box(
    points: np.ndarray, pose: np.ndarray, half_m: float, half_angle: float, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """The corners (m, map frame) of a box that holds ``points`` (sensor frame) at every pose within ``half_m``
    (x and y) and ``half_angle`` (rad) of ``pose``, widened by ``margin`` (m): the only part of a field that a
    search over those poses reads."""
    if points.shape[0] == 0:
        return pose[:2] - margin, pose[:2] + margin
    r = farthest_return(points)
    steps = max(2, int(math.ceil(half_angle / 0.1)))
    corners_lo, corners_hi = [], []
    for a in np.linspace(-half_angle, half_angle, 2 * steps + 1):
        q = transform(points, np.array([pose[0], pose[1], pose[2] + a]))
        corners_lo.append(q.min(axis=0))
        corners_hi.append(q.max(axis=0))
    # between two sampled yaws a point strays from the chord by at most r (1 - cos(step / 2))
    slack = r * (1.0 - math.cos(half_angle / steps / 2)) + half_m + margin
    return np.min(corners_lo, axis=0) - slack, np.max(corners_hi, axis=0) + slack
