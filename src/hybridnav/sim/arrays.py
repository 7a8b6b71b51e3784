"""The scene's arrays as the numba kernels take them: named tuples (numba passes them at no cost, and a field read by
name says what it is). Built once per scene by :class:`hybridnav.sim.engine.BatchSim`; the column layouts of the
arrays are :mod:`hybridnav.sim.layout`'s constants."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class StaticScene(NamedTuple):
    """The static geometry (map frame, m)."""

    #: (B, 7) boxes (``BOX_*`` columns: centre, cos and sin of the heading, half sizes, material)
    boxes: np.ndarray
    #: (C, 4) circles (``CIRCLE_*`` columns: centre, radius, material)
    circles: np.ndarray
    #: (S, 5) thin wall segments: x0, y0, x1, y1, material
    segs: np.ndarray
    #: (P, 2) int64: [start, end) ranges into ``segs`` of closed polygons (for containment)
    polys: np.ndarray
    #: (h, w) uint8 occupancy (1: wall), or (0, 0)
    grid: np.ndarray
    #: (6,) the grid's pose and resolution (``GRID_*`` indices)
    gmeta: np.ndarray


class MovingObstacles(NamedTuple):
    """The moving obstacles: their shape and how they move."""

    #: (K,) int64 circle or box (``KIND_*``)
    kind: np.ndarray
    #: (K, 2) radius and 0, or half length and half width (m)
    size: np.ndarray
    #: (K,) int64 orbit, waypoints or random walk (``MOTION_*``)
    motion: np.ndarray
    #: (K, 8) the motion's parameters (``ORBIT_*``, ``LOOP_*``, ``WALK_*`` columns)
    params: np.ndarray
    #: (K, Wmax + 1, 2) the closed waypoint loop (the last one is the first again), or a walk's start (m)
    waypoints: np.ndarray
    #: (K, Wmax + 1) cumulative arc length along the loop (m)
    cum: np.ndarray
    #: (K,) int64 number of loop vertices + 1
    n_waypoints: np.ndarray
    #: (K,) int64 the obstacle's slot in the per-env dynamic box or circle array
    slot: np.ndarray


class TargetShape(NamedTuple):
    """The target object: its tiers (box, or a trophy's cup, stem and base)."""

    #: (T, 5) stacked shapes, bottom to top (``TIER_*`` columns: shape, half length or radius, half width, z0, z1)
    tiers: np.ndarray
    #: the tier the LiDAR plane cuts (-1: none: the LiDAR does not see the target)
    lidar_tier: int
    #: the target's material (colour index)
    material: int


class EnvState(NamedTuple):
    """The state of every env (one row per env), updated in place by the kernels."""

    #: (N, 3) [x, y, theta] in the map frame (m, rad)
    poses: np.ndarray
    #: (N, 2) [v m/s, w rad/s]
    vels: np.ndarray
    #: (N,) time in the episode (s)
    times: np.ndarray
    #: (N,) int64 control steps this episode
    steps: np.ndarray
    #: (N,) int64 episode counters
    episodes: np.ndarray
    #: (N,) uint64 random-stream keys
    keys: np.ndarray
    #: (N, K, 3) moving-obstacle states [x, y, yaw]
    obst: np.ndarray
    #: (N, Db, 7) moving boxes as drawn (``BOX_*`` columns)
    dboxes: np.ndarray
    #: (N, Dc, 4) moving circles as drawn (``CIRCLE_*`` columns)
    dcircles: np.ndarray
    #: (N, 4) the target [x, y, cos yaw, sin yaw]
    tgt: np.ndarray
    #: (N,) int64 step limit of each episode
    limits: np.ndarray


class Sensed(NamedTuple):
    """What the sensors write for every env."""

    #: (N, k) LiDAR ranges (m)
    scans: np.ndarray
    #: (N, obs_dim) float32 observations (Eq. 3 and the options)
    obs: np.ndarray
    #: (N, 4) int64 the target's box in the image (left, top, right, bottom; -1 when unseen)
    tbox: np.ndarray
    #: (N,) the true nearest obstacle distance (m)
    min_range: np.ndarray


class Outcome(NamedTuple):
    """A step's outcome for every env."""

    #: (N,) reward
    reward: np.ndarray
    #: (N, len(TERM_NAMES)) the reward's terms
    terms: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    success: np.ndarray
    collision: np.ndarray
