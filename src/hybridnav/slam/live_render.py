"""The occupancy grid (:class:`GridMap`) and the one caster of scans into it (:class:`LiveRender`): a full render
(:func:`hybridnav.slam.output.render`) is one call from an empty grid; the live map is rendered incrementally:
each keyframe's rays are cast into the grid once, while the poses the grid was cast from stay as they were. The
mapper adds a keyframe without moving the others; a loop closure re-solves the graph and moves them all, and then
the grid is cast again from scratch. Between, a map publication costs the new keyframes, not all of them (a full
render grows with the map: about 0.4 ms a keyframe here).

The cells are those of :func:`hybridnav.slam.output.render` (the same origin grid, the same casts in the same order),
so the probabilities agree with a full render cell for cell; the grid only extends further (it grows by at least
``grow_m`` at a time, not to the last keyframe's ray). A re-solve that moves no keyframe farther than
``tolerance_m`` (one cell by default) from where it was cast, nor turns one by more than ``tolerance_rad`` (one cell
at 10 m), keeps the grid: the published map is then off by less than a cell until a larger correction renders it
again (the map saved to disk is always a full render).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridnav.geometry import transform
from hybridnav.slam import kernels as K
from hybridnav.slam.config import SlamConfig

#: map_server's defaults: a cell is occupied above 0.65, free below 0.196
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196


@dataclass(frozen=True)
class GridMap:
    """Occupancy probabilities (H, W) (row 0 at the bottom: +y up), NaN where never observed; the map-frame corner
    of cell (0, 0) (m) and the cell size (m)."""

    probability: np.ndarray
    origin: tuple[float, float]
    resolution: float

    def occupied(self) -> np.ndarray:
        out: np.ndarray = np.nan_to_num(self.probability, nan=0.0) > OCCUPIED_THRESH
        return out

    def free(self) -> np.ndarray:
        out: np.ndarray = np.nan_to_num(self.probability, nan=1.0) < FREE_THRESH
        return out


class LiveRender:
    """The grid of the keyframes cast so far: their poses (map frame, m, rad) and the log-odds and seen counts.

    ``reversible``: the casts are kept as plain sums (log-odds unclamped, rays counted; clamped to the grid's
    bounds when read), so a keyframe that a re-solve moved is taken out of the grid (cast again with the opposite
    sign from where it was cast) and put back from its new pose, instead of the grid being cast again from scratch:
    a loop closure costs the keyframes it moved, at most ``max_recast`` of them per call (the farthest moved first;
    the rest at the next calls), so the live map's cost does not grow with the map. The grid then agrees with a
    full render wherever no cell's running sum went past the bounds (a full render clamps after each ray)."""

    def __init__(
        self,
        cfg: SlamConfig,
        grow_m: float = 10.0,
        tolerance_m: float | None = None,
        tolerance_rad: float | None = None,
        reversible: bool = False,
        max_recast: int | None = None,
    ) -> None:
        self.cfg, self.grow_m = cfg, grow_m
        self.tolerance_m = cfg.resolution_m if tolerance_m is None else tolerance_m
        self.tolerance_rad = cfg.resolution_m / 10.0 if tolerance_rad is None else tolerance_rad
        self.reversible, self.max_recast = reversible, max_recast
        self.poses = np.zeros((0, 3))
        self.lo = np.zeros((0, 0))
        self.seen = np.zeros((0, 0))
        self.origin = (0.0, 0.0)
        #: the probabilities of the grid as last read (updated where casts touched it)
        self._prob: np.ndarray | None = None
        #: full renders, keyframes cast, and keyframes taken out and cast again (reversible), for the figures
        self.full = 0
        self.cast = 0
        self.recast = 0

    def render(self, poses: np.ndarray, points: list[np.ndarray], free: list[np.ndarray] | None = None) -> GridMap:
        """The map of keyframes at ``poses`` (K, 3) with ``points`` (base frame) and ``free`` (their no-return ray
        ends, base frame); casts only the keyframes added since the last call when the earlier poses are the same
        (and, reversible, those moved since they were cast)."""
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        n = len(self.poses)
        moved = self._moved(poses[:n]) if n <= len(poses) and self.lo.size else np.zeros(0, np.int64)
        if n > len(poses) or self.lo.size == 0 or (moved.size and not self.reversible):
            self.lo, self.seen, self.poses, n = np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 3)), 0
            moved = np.zeros(0, np.int64)
            self.full += 1
        if self.max_recast is not None:
            moved = moved[: self.max_recast]
        ks = [int(k) for k in moved]
        out = [self._rays(k, self.poses[k], points, free) for k in ks]  # taken out from where they were cast
        back = [self._rays(k, poses[k], points, free) for k in ks]
        new = [self._rays(k, poses[k], points, free) for k in range(n, len(poses))]
        self._cover([r[1] for r in back + new] + [poses[:, :2]])
        for rays in out:
            self._cast(rays, -1.0)
        for rays in back + new:
            self._cast(rays, 1.0)
        self.cast += len(new) + len(back)
        self.recast += len(back)
        self.poses = np.vstack((self.poses, poses[n:]))  # the poses each keyframe was cast from
        self.poses[moved] = poses[moved]
        prob = self._update_probability([r[:2] for r in out + back + new])
        return GridMap(prob.copy(), self.origin, self.cfg.resolution_m)

    def _update_probability(self, casts: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """The probabilities (NaN never observed) where ``casts`` ((origin pose, ray ends) in the map frame) touched
        the grid; the whole grid when it is new or grew."""
        if self._prob is None or self._prob.shape != self.lo.shape:
            self._prob = np.empty(self.lo.shape)
            window = (0, self.lo.shape[0], 0, self.lo.shape[1])
        elif not casts:
            return self._prob
        else:
            pts = np.concatenate([np.vstack((ends, pose[None, :2])) for pose, ends in casts])
            res, (ox, oy) = self.cfg.resolution_m, self.origin
            h, w = self.lo.shape
            lo_xy, hi_xy = pts.min(axis=0), pts.max(axis=0)
            window = (
                max(0, int((lo_xy[1] - oy) / res) - 1),
                min(h, int((hi_xy[1] - oy) / res) + 2),
                max(0, int((lo_xy[0] - ox) / res) - 1),
                min(w, int((hi_xy[0] - ox) / res) + 2),
            )
        j0, j1, i0, i1 = window
        lo = self.lo[j0:j1, i0:i1]
        if self.reversible:
            lo = np.clip(lo, -10.0, 10.0)
        prob = 1.0 / (1.0 + np.exp(-lo))
        prob[self.seen[j0:j1, i0:i1] <= 0.5] = np.nan
        self._prob[j0:j1, i0:i1] = prob
        return self._prob

    @staticmethod
    def _rays(
        k: int, pose: np.ndarray, points: list[np.ndarray], free: list[np.ndarray] | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keyframe ``k``'s rays from ``pose``: (the pose, the ray ends in the map frame, which end is a hit)."""
        f = free[k] if free is not None else np.zeros((0, 2))
        pts = np.concatenate((points[k], f)) if f.shape[0] else points[k]
        hit = np.arange(pts.shape[0]) < points[k].shape[0]
        return pose, transform(pts, pose), hit

    def _cast(self, rays: tuple[np.ndarray, np.ndarray, np.ndarray], sign: float) -> None:
        """One keyframe's rays into the grid (``sign`` -1: out of it again; reversible grids only)."""
        pose, ends, hit = rays
        if not ends.shape[0]:
            return
        c, res = self.cfg, self.cfg.resolution_m
        l_hit = sign * math.log(c.hit_probability / (1 - c.hit_probability))
        l_miss = sign * math.log(c.miss_probability / (1 - c.miss_probability))
        ox, oy = self.origin
        origins = np.repeat(pose[None, :2], ends.shape[0], axis=0)
        lo_min, lo_max, seen_max = (-math.inf, math.inf, math.inf) if self.reversible else (-10.0, 10.0, 1.0)
        K.cast_log_odds(self.lo, ox, oy, res, origins, ends, hit, l_hit, l_miss, lo_min, lo_max)
        K.cast_log_odds(
            self.seen, ox, oy, res, origins, ends, np.ones(ends.shape[0], np.bool_), sign, sign, -math.inf, seen_max
        )

    def _moved(self, poses: np.ndarray) -> np.ndarray:
        """The keyframes now farther than the tolerances from the pose they were cast from, farthest first."""
        if not len(poses):
            return np.zeros(0, np.int64)
        d = np.hypot(*(poses[:, :2] - self.poses[:, :2]).T)
        turn = np.abs(np.remainder(poses[:, 2] - self.poses[:, 2] + np.pi, 2 * np.pi) - np.pi)
        far = np.flatnonzero((d > self.tolerance_m) | (turn > self.tolerance_rad))
        return far[np.argsort(-(d[far] / self.tolerance_m + turn[far] / self.tolerance_rad), kind="stable")]

    def _cover(self, parts: list[np.ndarray]) -> None:
        """Grow the grid (keeping its cells where they are) so that every point of ``parts`` is 1 m inside it."""
        pts = [p for p in parts if p.size]
        if not pts:
            return
        allp = np.concatenate(pts)
        res = self.cfg.resolution_m
        lo, hi = allp.min(axis=0) - 1.0, allp.max(axis=0) + 1.0
        h, w = self.lo.shape
        ox, oy = self.origin
        if self.lo.size and lo[0] >= ox and lo[1] >= oy and hi[0] <= ox + w * res and hi[1] <= oy + h * res:
            return
        if self.lo.size:  # grow by at least grow_m on each side that is short, on the same cell boundaries
            g = self.grow_m
            lo = np.minimum(lo, [ox, oy]) - np.where(lo < [ox, oy], g, 0.0)
            hi = np.maximum(hi, [ox + w * res, oy + h * res]) + np.where(hi > [ox + w * res, oy + h * res], g, 0.0)
        nx, ny = math.floor(lo[0] / res) * res, math.floor(lo[1] / res) * res
        nw, nh = int(math.ceil((hi[0] - nx) / res)), int(math.ceil((hi[1] - ny) / res))
        lo_new, seen_new = np.zeros((nh, nw)), np.zeros((nh, nw))
        if self.lo.size:
            i0, j0 = round((ox - nx) / res), round((oy - ny) / res)
            lo_new[j0 : j0 + h, i0 : i0 + w] = self.lo
            seen_new[j0 : j0 + h, i0 : i0 + w] = self.seen
        self.lo, self.seen, self.origin = lo_new, seen_new, (nx, ny)
        self._prob = None
