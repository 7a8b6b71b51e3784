"""Episode starts and targets (numba): drawn from the env's own random stream, clear of the static scene, the
moving obstacles' paths and each other."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim import kernels as K
from hybridnav.sim import noise
from hybridnav.sim.arrays import MovingObstacles, StaticScene
from hybridnav.sim.clearance import clearance
from hybridnav.sim.layout import (
    KIND_CIRCLE,
    MOTION_ORBIT,
    MOTION_WAYPOINTS,
    ORBIT_CX,
    ORBIT_CY,
    ORBIT_R,
    STREAM_SPAWN,
)


@njit(cache=True)
def near_obstacle_paths(x: float, y: float, need: float, M: MovingObstacles) -> bool:
    """True when (x, y) lies within ``need`` (m) plus the obstacle size of an orbit or waypoint path."""
    m_type = M.motion
    p = M.params
    m_size = M.size
    for k in range(m_type.shape[0]):
        circle = M.kind[k] == KIND_CIRCLE
        size = max(m_size[k, 0], m_size[k, 1]) if circle else math.hypot(m_size[k, 0], m_size[k, 1])
        if m_type[k] == MOTION_ORBIT:
            if abs(math.hypot(x - p[k, ORBIT_CX], y - p[k, ORBIT_CY]) - p[k, ORBIT_R]) < need + size:
                return True
        elif m_type[k] == MOTION_WAYPOINTS:
            wp = M.waypoints
            for j in range(M.n_waypoints[k] - 1):
                d = K.dist_point_segment(x, y, wp[k, j, 0], wp[k, j, 1], wp[k, j + 1, 0], wp[k, j + 1, 1])
                if d < need + size:
                    return True
    return False


@njit(cache=True)
def sample_episode(
    key: int,
    episode: int,
    cells: np.ndarray,
    res: float,
    robot_need: float,
    target_need: float,
    min_goal: float,
    max_goal: float,
    S: StaticScene,
    M: MovingObstacles,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    pose: np.ndarray,
    tg: np.ndarray,
    max_tries: int,
) -> bool:
    """Draw a collision-free start pose and a target position for one episode from the (key, episode)
    stream, with the obstacles already at their t = 0 poses. False when ``max_tries`` draws all failed."""
    kk = noise.stream_key(key, STREAM_SPAWN, episode)
    m = cells.shape[0]
    if m == 0:
        return False
    c = 0
    found = False
    for _ in range(max_tries):
        i = min(m - 1, int(noise.uniform01(kk, c) * m))
        x = cells[i, 0] + res * noise.uniform01(kk, c + 1)
        y = cells[i, 1] + res * noise.uniform01(kk, c + 2)
        th = 2.0 * math.pi * noise.uniform01(kk, c + 3) - math.pi
        c += 4
        if clearance(x, y, robot_need, S, dboxes, dcircles) >= robot_need:
            pose[0] = x
            pose[1] = y
            pose[2] = th
            found = True
            break
    if not found:
        return False
    for _ in range(max_tries):
        i = min(m - 1, int(noise.uniform01(kk, c) * m))
        x = cells[i, 0] + res * noise.uniform01(kk, c + 1)
        y = cells[i, 1] + res * noise.uniform01(kk, c + 2)
        yaw = 2.0 * math.pi * noise.uniform01(kk, c + 3)
        c += 4
        d = math.hypot(x - pose[0], y - pose[1])
        if d < min_goal or d > max_goal:
            continue
        if clearance(x, y, target_need, S, dboxes, dcircles) < target_need:
            continue
        if near_obstacle_paths(x, y, target_need, M):
            continue
        tg[0] = x
        tg[1] = y
        tg[2] = math.cos(yaw)
        tg[3] = math.sin(yaw)
        return True
    return False
