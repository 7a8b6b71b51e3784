"""Moving-obstacle tracker for the local planner (beyond ROS's DWA, which treats everything as static).

Scan hits that the static map does not explain are clustered (consecutive beams closer than ``gap_m``) into
roughly round obstacles, associated with the tracks of the last scan and given a smoothed velocity. Tracking
runs in an odometry frame integrated from the robot's own velocity, so localization noise does not become
obstacle velocity; :meth:`predictions` hands the tracks to the planner in the map frame of the current estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hybridnav.planning.costmap import Costmap, squared_edt
from hybridnav.types import LaserScan, Pose2D, Twist


@njit(cache=True)
def runs(pts: np.ndarray, idx: np.ndarray, gap: float) -> np.ndarray:
    """The runs of ``idx`` (ascending point indices) in which each index follows the one before and its point
    (``pts`` (N, 2), m) lies within ``gap`` (m) of that one's: run ``k`` is ``idx[out[k]:out[k + 1]]``."""
    n = idx.shape[0]
    out = np.empty(n + 1, dtype=np.int64)
    out[0] = 0
    if n == 0:
        return out[:1]
    k = 1
    for q in range(1, n):
        a, b = idx[q - 1], idx[q]
        if not (b == a + 1 and math.hypot(pts[b, 0] - pts[a, 0], pts[b, 1] - pts[a, 1]) <= gap):
            out[k] = q
            k += 1
    out[k] = n
    return out[: k + 1]


@dataclass(frozen=True)
class TrackerConfig:
    gap_m: float = 0.15
    static_margin_m: float = 0.2
    max_range_m: float = 3.0
    associate_m: float = 0.35
    smoothing: float = 0.5
    max_speed_mps: float = 0.6
    forget_s: float = 0.6
    min_points: int = 3
    #: a track this fast is a moving obstacle: predicted by the planner, not marked in the costmap (m/s)
    moving_mps: float = 0.05


@dataclass
class Track:
    x: float  # odometry frame, m
    y: float
    vx: float
    vy: float
    r: float
    last_t: float
    hits: int = 1


class ObstacleTracker:
    def __init__(self, static: Costmap, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.static = static
        d2 = squared_edt(static.static_lethal)
        self._near_static = np.sqrt(d2) * static.resolution <= self.config.static_margin_m
        self.reset()

    def reset(self) -> None:
        self.tracks: list[Track] = []
        self._odom = np.zeros(3)
        self._t: float | None = None

    def _near_map(self, xy: np.ndarray) -> np.ndarray:
        cm = self.static
        i = np.floor((xy[:, 0] - cm.origin[0]) / cm.resolution).astype(np.int64)
        j = np.floor((xy[:, 1] - cm.origin[1]) / cm.resolution).astype(np.int64)
        h, w = cm.shape
        inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
        out = np.ones(len(xy), dtype=bool)
        out[inside] = self._near_static[j[inside], i[inside]]
        return out

    def update(
        self,
        pose_est: Pose2D,
        velocity: Twist,
        scan: LaserScan,
        t: float,
        ignore_xy: tuple[float, float] | None = None,
        ignore_r: float = 0.0,
    ) -> np.ndarray:
        """Take one scan; returns the per-beam mask of hits the costmap may mark (False: on a moving track)."""
        cfg = self.config
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        # odometry frame: integrate the robot's own velocity
        x, y, th = self._odom
        if dt > 0:
            thm = th + 0.5 * velocity.w * dt
            self._odom = np.array(
                [x + velocity.v * dt * math.cos(thm), y + velocity.v * dt * math.sin(thm), th + velocity.w * dt]
            )
        valid = scan.valid() & (scan.ranges <= cfg.max_range_m)
        markable = np.ones(len(scan.ranges), dtype=bool)
        if not valid.any():
            self._age(t)
            return markable
        r = scan.ranges[valid]
        a = scan.angles[valid]
        # map-frame hits (for the static filter) and odometry-frame hits (for tracking), from the LiDAR's mount
        lx = scan.origin_x_m + r * np.cos(a)
        ly = scan.origin_y_m + r * np.sin(a)
        r = np.hypot(lx, ly)
        a = np.arctan2(ly, lx)
        am = pose_est.theta + a
        hm = np.stack([pose_est.x + r * np.cos(am), pose_est.y + r * np.sin(am)], axis=1)
        keep = ~self._near_map(hm)
        if ignore_xy is not None and ignore_r > 0:
            keep &= np.hypot(hm[:, 0] - ignore_xy[0], hm[:, 1] - ignore_xy[1]) > ignore_r
        ox, oy, oth = self._odom
        ao = oth + a
        ho = np.stack([ox + r * np.cos(ao), oy + r * np.sin(ao)], axis=1)
        clusters, members = self._cluster(ho, keep)
        moving = self._associate(clusters, t)
        beam_idx = np.flatnonzero(valid)
        for c, is_moving in enumerate(moving):
            if is_moving:
                markable[beam_idx[members[c]]] = False
        self._age(t)
        return markable

    def _cluster(self, pts: np.ndarray, keep: np.ndarray) -> tuple[list[tuple[float, float, float]], list[list[int]]]:
        cfg = self.config
        out: list[tuple[float, float, float]] = []
        members: list[list[int]] = []
        idx = np.flatnonzero(keep)
        if len(idx) == 0:
            return out, members
        cuts = runs(np.ascontiguousarray(pts, dtype=np.float64), idx.astype(np.int64), float(cfg.gap_m))
        groups: list[list[int]] = [idx[cuts[k] : cuts[k + 1]].tolist() for k in range(len(cuts) - 1)]
        # the scan wraps around: join the last group to the first when they touch
        wraps = len(groups) > 1 and groups[0][0] == 0 and groups[-1][-1] == len(pts) - 1
        if wraps and math.hypot(*(pts[0] - pts[-1])) <= cfg.gap_m:
            groups[0] = groups[-1] + groups[0]
            groups.pop()
        for g in groups:
            if len(g) < cfg.min_points:
                continue
            p = pts[g]
            ends = math.hypot(*(p[-1] - p[0]))
            c = p.mean(axis=0)
            radius = max(0.5 * ends, 0.05)
            if radius > 0.6:  # a wall the map does not have, not a round obstacle: leave it to the costmap
                continue
            # the visible arc's centroid lies in front of the centre: push it back along the view ray
            ox, oy = self._odom[0], self._odom[1]
            d = math.hypot(c[0] - ox, c[1] - oy)
            if d > 1e-6:
                c = c + (c - np.array([ox, oy])) / d * (0.5 * radius)
            out.append((float(c[0]), float(c[1]), radius + 0.02))
            members.append(g)
        return out, members

    def _associate(self, clusters: list[tuple[float, float, float]], t: float) -> list[bool]:
        """Match clusters to tracks; returns per cluster whether its track moves (>= ``moving_mps``)."""
        cfg = self.config
        used: set[int] = set()
        moving: list[bool] = []
        for cx, cy, cr in clusters:
            best, best_d = None, cfg.associate_m
            for k, tr in enumerate(self.tracks):
                if k in used:
                    continue
                px, py = tr.x + tr.vx * (t - tr.last_t), tr.y + tr.vy * (t - tr.last_t)
                d = math.hypot(cx - px, cy - py)
                if d < best_d:
                    best, best_d = k, d
            if best is None:
                self.tracks.append(Track(cx, cy, 0.0, 0.0, cr, t))
                used.add(len(self.tracks) - 1)
                moving.append(False)
                continue
            tr = self.tracks[best]
            used.add(best)
            el = t - tr.last_t
            if el > 1e-6:
                mvx, mvy = (cx - tr.x) / el, (cy - tr.y) / el
                s = cfg.smoothing if tr.hits > 1 else 0.0
                tr.vx = s * tr.vx + (1 - s) * mvx
                tr.vy = s * tr.vy + (1 - s) * mvy
                sp = math.hypot(tr.vx, tr.vy)
                if sp > cfg.max_speed_mps:
                    tr.vx *= cfg.max_speed_mps / sp
                    tr.vy *= cfg.max_speed_mps / sp
            tr.x, tr.y, tr.r, tr.last_t = cx, cy, max(0.7 * tr.r + 0.3 * cr, cr), t
            tr.hits += 1
            moving.append(math.hypot(tr.vx, tr.vy) >= cfg.moving_mps)
        return moving

    def _age(self, t: float) -> None:
        self.tracks = [tr for tr in self.tracks if t - tr.last_t <= self.config.forget_s]

    def predictions(self, pose_est: Pose2D) -> np.ndarray:
        """Tracks as (D, 5) [x, y, vx, vy, radius] in the map frame of ``pose_est`` (m, m/s); only tracks seen
        at least twice (so they have a velocity)."""
        ox, oy, oth = self._odom
        dth = pose_est.theta - oth
        c, s = math.cos(dth), math.sin(dth)
        rows = []
        for tr in self.tracks:
            if tr.hits < 2:
                continue
            rx, ry = tr.x - ox, tr.y - oy
            rows.append(
                [
                    pose_est.x + c * rx - s * ry,
                    pose_est.y + s * rx + c * ry,
                    c * tr.vx - s * tr.vy,
                    s * tr.vx + c * tr.vy,
                    tr.r,
                ]
            )
        return np.array(rows, dtype=np.float64).reshape(-1, 5)
