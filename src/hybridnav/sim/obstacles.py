"""Moving obstacles (numba): their pose at a time, their start, their random walk, and the per-env arrays of their
current boxes and circles that the ray casts and collision tests read. ``M`` is the scene's
:class:`~hybridnav.sim.arrays.MovingObstacles`; ``state[k] = [x, y, yaw]`` of obstacle k in the map frame (m, rad)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim import kernels as K
from hybridnav.sim import noise
from hybridnav.sim.arrays import MovingObstacles
from hybridnav.sim.layout import (
    BOX_COS,
    BOX_HALF_L,
    BOX_HALF_W,
    BOX_MAT,
    BOX_SIN,
    BOX_X,
    BOX_Y,
    CIRCLE_MAT,
    CIRCLE_R,
    CIRCLE_X,
    CIRCLE_Y,
    KIND_CIRCLE,
    LOOP_SPEED,
    LOOP_YAW,
    MAT_MOVING,
    MOTION_ORBIT,
    MOTION_RANDOM,
    MOTION_WAYPOINTS,
    ORBIT_CX,
    ORBIT_CY,
    ORBIT_PHASE,
    ORBIT_R,
    ORBIT_RATE,
    ORBIT_YAW,
    STREAM_WANDER,
    STREAM_WANDER_INIT,
    WALK_HAS_START,
    WALK_SPEED,
    WALK_TURN_STD,
    WALK_X0,
    WALK_X1,
    WALK_Y0,
    WALK_Y1,
)


@njit(cache=True)
def obstacle_pose(k: int, t: float, M: MovingObstacles, state: np.ndarray) -> None:
    """Write the pose at time ``t`` (s) of analytically moving obstacle ``k`` into ``state[k]``."""
    m_type = M.motion
    p = M.params
    if m_type[k] == MOTION_ORBIT:
        a = p[k, ORBIT_PHASE] + p[k, ORBIT_RATE] * t
        state[k, 0] = p[k, ORBIT_CX] + p[k, ORBIT_R] * math.cos(a)
        state[k, 1] = p[k, ORBIT_CY] + p[k, ORBIT_R] * math.sin(a)
        state[k, 2] = a + p[k, ORBIT_YAW]
    elif m_type[k] == MOTION_WAYPOINTS:  # a closed loop at constant speed
        wp = M.waypoints
        cum = M.cum
        n = M.n_waypoints[k]
        total = cum[k, n - 1]
        s = (p[k, LOOP_SPEED] * t) % total if total > 0 else 0.0
        j = 0
        while j < n - 2 and cum[k, j + 1] < s:
            j += 1
        seg = cum[k, j + 1] - cum[k, j]
        u = (s - cum[k, j]) / seg if seg > 0 else 0.0
        state[k, 0] = wp[k, j, 0] + u * (wp[k, j + 1, 0] - wp[k, j, 0])
        state[k, 1] = wp[k, j, 1] + u * (wp[k, j + 1, 1] - wp[k, j, 1])
        state[k, 2] = p[k, LOOP_YAW]


@njit(cache=True)
def init_obstacles(key: int, episode: int, M: MovingObstacles, state: np.ndarray) -> None:
    """Place every moving obstacle at its episode start (t = 0); random walkers start where the spec or the
    (key, episode) stream says."""
    m_type = M.motion
    p = M.params
    wp = M.waypoints
    m_size = M.size
    kk = noise.stream_key(key, STREAM_WANDER_INIT, episode)
    for k in range(m_type.shape[0]):
        if m_type[k] == MOTION_RANDOM:
            inset = max(m_size[k, 0], m_size[k, 1])
            if p[k, WALK_HAS_START] > 0:
                state[k, 0] = wp[k, 0, 0]
                state[k, 1] = wp[k, 0, 1]
            else:
                span_x = max(p[k, WALK_X1] - p[k, WALK_X0] - 2 * inset, 0.0)
                span_y = max(p[k, WALK_Y1] - p[k, WALK_Y0] - 2 * inset, 0.0)
                state[k, 0] = p[k, WALK_X0] + inset + noise.uniform01(kk, 3 * k) * span_x
                state[k, 1] = p[k, WALK_Y0] + inset + noise.uniform01(kk, 3 * k + 1) * span_y
            state[k, 2] = 2.0 * math.pi * noise.uniform01(kk, 3 * k + 2)
        else:
            obstacle_pose(k, 0.0, M, state)


@njit(cache=True)
def advance_obstacles(
    key: int, episode: int, step: int, t: float, dt: float, M: MovingObstacles, state: np.ndarray
) -> None:
    """Advance one env's moving obstacles to time ``t`` (s), the random walkers by one step of ``dt``."""
    m_type = M.motion
    p = M.params
    m_size = M.size
    kk = noise.stream_key(key, STREAM_WANDER, (episode << 32) + step)
    for k in range(m_type.shape[0]):
        if m_type[k] == MOTION_RANDOM:
            head = state[k, 2] + p[k, WALK_TURN_STD] * math.sqrt(dt) * noise.normal01(kk, k)
            x = state[k, 0] + p[k, WALK_SPEED] * dt * math.cos(head)
            y = state[k, 1] + p[k, WALK_SPEED] * dt * math.sin(head)
            inset = max(m_size[k, 0], m_size[k, 1])
            lo_x = p[k, WALK_X0] + inset
            hi_x = p[k, WALK_X1] - inset
            lo_y = p[k, WALK_Y0] + inset
            hi_y = p[k, WALK_Y1] - inset
            if x < lo_x or x > hi_x:
                head = math.pi - head
                x = min(max(x, lo_x), hi_x)
            if y < lo_y or y > hi_y:
                head = -head
                y = min(max(y, lo_y), hi_y)
            state[k, 0] = x
            state[k, 1] = y
            state[k, 2] = K.wrap_angle(head)
        else:
            obstacle_pose(k, t, M, state)


@njit(cache=True)
def write_dynamic(M: MovingObstacles, state: np.ndarray, dboxes: np.ndarray, dcircles: np.ndarray) -> None:
    """Turn obstacle poses ``state`` (K, 3) into one env's ray-castable boxes (Db, 7) and circles (Dc, 4)."""
    m_kind = M.kind
    m_size = M.size
    m_slot = M.slot
    for k in range(m_kind.shape[0]):
        s = m_slot[k]
        if m_kind[k] == KIND_CIRCLE:
            dcircles[s, CIRCLE_X] = state[k, 0]
            dcircles[s, CIRCLE_Y] = state[k, 1]
            dcircles[s, CIRCLE_R] = m_size[k, 0]
            dcircles[s, CIRCLE_MAT] = MAT_MOVING
        else:
            dboxes[s, BOX_X] = state[k, 0]
            dboxes[s, BOX_Y] = state[k, 1]
            dboxes[s, BOX_COS] = math.cos(state[k, 2])
            dboxes[s, BOX_SIN] = math.sin(state[k, 2])
            dboxes[s, BOX_HALF_L] = m_size[k, 0]
            dboxes[s, BOX_HALF_W] = m_size[k, 1]
            dboxes[s, BOX_MAT] = MAT_MOVING
