"""Batched kernels over N independent envs (numba, parallel over envs): step, reset, observe, render.

Inputs, as :class:`~hybridnav.sim.engine.BatchSim` packs them:

- ``params``: float64 parameter vector, indexed by the ``P_*`` constants below; ``weights``: the reward weights,
  ``W_*``.
- ``angles``: (2, k) cos and sin of the k beam angles (robot frame).
- ``state``: the state of every env (:class:`~hybridnav.sim.arrays.EnvState`); ``sensed``: what the sensors write
  (:class:`~hybridnav.sim.arrays.Sensed`); ``outcome``: a step's outcome (:class:`~hybridnav.sim.arrays.Outcome`).
- ``static``, ``moving``, ``target``: the static scene, the moving obstacles and the target's shape
  (:class:`~hybridnav.sim.arrays.StaticScene`, :class:`~hybridnav.sim.arrays.MovingObstacles`,
  :class:`~hybridnav.sim.arrays.TargetShape`).
- ``footprint``: the robot's polygon footprint (n, 2) in the robot frame (m); (0, 2) for a circle of
  ``params[P_RADIUS]``.
  With a polygon, ``params[P_RADIUS]`` is its circumscribed radius (spawning keeps that much clearance, so any
  heading is free) and ``P[P_RIN]`` its inscribed radius.
- The LiDAR sits at (``P[P_LIDAR_X]``, ``P[P_LIDAR_Y]``) and the camera ``P[P_CAM_X]`` ahead, robot frame (m).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from hybridnav.sim import camera, clearance, lidar, motion, obstacles, spawning
from hybridnav.sim import kernels as K
from hybridnav.sim.arrays import EnvState, MovingObstacles, Outcome, Sensed, StaticScene, TargetShape

# parameter vector layout
(
    P_DT,
    P_RADIUS,
    P_VMIN,
    P_VMAX,
    P_WMAX,
    P_ACC_V,
    P_ACC_W,
    P_MIN_R,
    P_MAX_R,
    P_NOISE,
    P_DROPOUT,
    P_NO_RETURN,
    P_CAM_F,
    P_CAM_H,
    P_CAM_W,
    P_CAM_HPX,
    P_REACH,
    P_ABSENT,
    P_OBS_FLAG,
    P_OBS_GOAL,
    P_OBS_LAST,
    P_DIAG,
    P_SPAWN_MARGIN,
    P_MIN_GOAL,
    P_MAX_GOAL,
    P_TARGET_NEED,
    P_WALL_H,
    P_RIN,
    P_LIDAR_X,
    P_LIDAR_Y,
    P_CAM_X,
    P_SIZE,
) = range(32)

# reward weights layout
(W_DIS, W_LAMBDA, W_ANGLE, W_ACTION, W_SCAN, W_SCAN_THR, W_REACH, W_COLLISION, W_PROGRESS, W_SIZE) = range(10)

# reward terms reported, in this order
TERM_NAMES = ("r_dis", "r_angle", "r_action", "r_scan", "r_progress", "r_terminal")
(TERM_DIS, TERM_ANGLE, TERM_ACTION, TERM_SCAN, TERM_PROGRESS, TERM_TERMINAL) = range(6)


# The entry kernels called from Python take the bundles as plain tuples (numba unboxes those fastest; a named tuple
# costs more per argument and call) and name them before the work starts; the parallel loops
# get the named tuples from them (numba's parallel lowering cannot unpack a tuple built inside its function).


@njit(cache=True, inline="always")
def sensor_pose(pose: np.ndarray, mx: float, my: float) -> np.ndarray:
    """The pose [x, y, theta] (map frame) of a sensor mounted at (mx, my) in the robot frame of ``pose``."""
    if mx == 0.0 and my == 0.0:
        return pose
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    out = np.empty(3)
    out[0] = pose[0] + c * mx - s * my
    out[1] = pose[1] + s * mx + c * my
    out[2] = pose[2]
    return out


@njit(cache=True)
def observe_one(
    i: int,
    params: np.ndarray,
    angles: np.ndarray,
    state: EnvState,
    sensed: Sensed,
    static: StaticScene,
    target: TargetShape,
) -> None:
    """Scan, locate the target in the image and write env i's observation and true minimum range (m)."""
    poses, vels, steps, episodes, keys = state.poses, state.vels, state.steps, state.episodes, state.keys
    dboxes, dcircles, tgt = state.dboxes, state.dcircles, state.tgt
    scans, obs, tbox, min_range = sensed.scans, sensed.obs, sensed.tbox, sensed.min_range
    counter = (episodes[i] << 32) + steps[i]
    lidar_pose = sensor_pose(poses[i], params[P_LIDAR_X], params[P_LIDAR_Y])
    min_range[i] = lidar.lidar_scan(
        lidar_pose,
        angles[0],
        angles[1],
        params[P_MIN_R],
        params[P_MAX_R],
        params[P_NOISE],
        params[P_DROPOUT],
        params[P_NO_RETURN],
        keys[i],
        counter,
        static,
        dboxes[i],
        dcircles[i],
        tgt[i],
        target,
        scans[i],
    )
    w = int(params[P_CAM_W])
    h = int(params[P_CAM_HPX])
    left, top, right, bottom = camera.target_box_in_image(
        sensor_pose(poses[i], params[P_CAM_X], 0.0),
        w,
        h,
        params[P_CAM_F],
        params[P_CAM_H],
        static,
        dboxes[i],
        dcircles[i],
        tgt[i],
        target,
    )
    tbox[i, 0] = left
    tbox[i, 1] = top
    tbox[i, 2] = right
    tbox[i, 3] = bottom
    max_r = params[P_MAX_R]
    k = angles.shape[1]
    if left >= 0:
        centre = (right - left) / 2.0 + left  # paper Eq. 2
        obs[i, 0] = 2.0 * centre / (w - 1) - 1.0
    else:
        obs[i, 0] = params[P_ABSENT]
    for j in range(k):
        r = scans[i, j]
        if not (r < max_r):  # inf, nan, or beyond range
            r = max_r
        obs[i, 1 + j] = r / max_r
    col = 1 + k
    if params[P_OBS_FLAG] > 0:
        obs[i, col] = 1.0 if left >= 0 else 0.0
        col += 1
    if params[P_OBS_GOAL] > 0:
        dx = tgt[i, 0] - poses[i, 0]
        dy = tgt[i, 1] - poses[i, 1]
        obs[i, col] = min(math.hypot(dx, dy) / params[P_DIAG], 1.0)
        obs[i, col + 1] = K.wrap_angle(math.atan2(dy, dx) - poses[i, 2]) / math.pi
        col += 2
    if params[P_OBS_LAST] > 0:
        vr = max(abs(params[P_VMAX]), abs(params[P_VMIN]), 1e-9)
        obs[i, col] = vels[i, 0] / vr
        obs[i, col + 1] = vels[i, 1] / params[P_WMAX]


@njit(cache=True)
def reset_one(
    i: int,
    params: np.ndarray,
    angles: np.ndarray,
    state: EnvState,
    sensed: Sensed,
    cells: np.ndarray,
    cell_res: float,
    static: StaticScene,
    moving: MovingObstacles,
    target: TargetShape,
) -> bool:
    """Start episode ``episodes[i]`` of env i: obstacles at t = 0, a sampled start and target, first obs."""
    poses, vels, times, steps, episodes, keys = (
        state.poses,
        state.vels,
        state.times,
        state.steps,
        state.episodes,
        state.keys,
    )
    obst, dboxes, dcircles, tgt = state.obst, state.dboxes, state.dcircles, state.tgt
    times[i] = 0.0
    steps[i] = 0
    vels[i, 0] = 0.0
    vels[i, 1] = 0.0
    obstacles.init_obstacles(keys[i], episodes[i], moving, obst[i])
    obstacles.write_dynamic(moving, obst[i], dboxes[i], dcircles[i])
    ok = spawning.sample_episode(
        keys[i],
        episodes[i],
        cells,
        cell_res,
        params[P_RADIUS] + params[P_SPAWN_MARGIN],
        params[P_TARGET_NEED],
        params[P_MIN_GOAL],
        params[P_MAX_GOAL],
        static,
        moving,
        dboxes[i],
        dcircles[i],
        poses[i],
        tgt[i],
        2000,
    )
    observe_one(i, params, angles, state, sensed, static, target)
    return ok


@njit(cache=True, parallel=True)
def _reset_parallel(
    mask: np.ndarray,
    params: np.ndarray,
    angles: np.ndarray,
    state: EnvState,
    sensed: Sensed,
    cells: np.ndarray,
    cell_res: float,
    static: StaticScene,
    moving: MovingObstacles,
    target: TargetShape,
    ok: np.ndarray,
) -> None:
    for i in prange(mask.shape[0]):
        if mask[i]:
            ok[i] = reset_one(i, params, angles, state, sensed, cells, cell_res, static, moving, target)


@njit(cache=True)
def reset_batch(
    mask: np.ndarray,
    params: np.ndarray,
    angles: np.ndarray,
    x: tuple,
    y: tuple,
    cells: np.ndarray,
    cell_res: float,
    s: tuple,
    m: tuple,
    t: tuple,
    ok: np.ndarray,
) -> None:
    """Reset every env with ``mask[i]``; ``ok[i]`` is False where no collision-free spawn was found. The bundles
    as plain tuples."""
    static, moving, target = StaticScene(*s), MovingObstacles(*m), TargetShape(*t)
    _reset_parallel(mask, params, angles, EnvState(*x), Sensed(*y), cells, cell_res, static, moving, target, ok)


@njit(cache=True)
def step_one(
    i: int,
    act: np.ndarray,
    params: np.ndarray,
    weights: np.ndarray,
    angles: np.ndarray,
    state: EnvState,
    sensed: Sensed,
    outcome: Outcome,
    static: StaticScene,
    moving: MovingObstacles,
    target: TargetShape,
    footprint: np.ndarray,
) -> None:
    """One control period of env i: command from the normalized action (Eq. 1), acceleration limits, exact
    arc integration with collision checks along it, obstacle motion, sensing, reward and termination."""
    poses, vels, times, steps, episodes, keys = (
        state.poses,
        state.vels,
        state.times,
        state.steps,
        state.episodes,
        state.keys,
    )
    obst, dboxes, dcircles, tgt, limits = state.obst, state.dboxes, state.dcircles, state.tgt, state.limits
    min_range = sensed.min_range
    reward, terms, terminated, truncated, success = (
        outcome.reward,
        outcome.terms,
        outcome.terminated,
        outcome.truncated,
        outcome.success,
    )
    collision = outcome.collision
    dt = params[P_DT]
    radius = params[P_RADIUS]
    a0 = min(1.0, max(-1.0, act[i, 0]))
    a1 = min(1.0, max(-1.0, act[i, 1]))
    # Eq. 1: [-1, 1] -> [vmin, vmax] (symmetric limits give v = a * vmax), w = a * wmax
    v = params[P_VMIN] + (a0 + 1.0) * 0.5 * (params[P_VMAX] - params[P_VMIN])
    w = a1 * params[P_WMAX]
    if params[P_ACC_V] > 0:
        dv = params[P_ACC_V] * dt
        v = min(vels[i, 0] + dv, max(vels[i, 0] - dv, v))
    if params[P_ACC_W] > 0:
        dw = params[P_ACC_W] * dt
        w = min(vels[i, 1] + dw, max(vels[i, 1] - dw, w))
    vels[i, 0] = v
    vels[i, 1] = w
    x0 = poses[i, 0]
    y0 = poses[i, 1]
    th0 = poses[i, 2]
    d_prev = math.hypot(tgt[i, 0] - x0, tgt[i, 1] - y0)
    times[i] += dt
    steps[i] += 1
    # obstacles move first, then the robot sweeps its arc against them
    obstacles.advance_obstacles(keys[i], episodes[i], steps[i], times[i], dt, moving, obst[i])
    obstacles.write_dynamic(moving, obst[i], dboxes[i], dcircles[i])
    # sub-steps of at most half the inscribed radius, for the centre and (a polygon's) corners alike
    sweep = max(abs(v), abs(w) * radius if footprint.shape[0] > 0 else 0.0) * dt
    nsub = max(1, int(math.ceil(sweep / (0.5 * params[P_RIN]))))
    V = np.empty((footprint.shape[0], 2))
    hit = False
    x = x0
    y = y0
    th = th0
    for s in range(1, nsub + 1):
        x, y, th = motion.integrate_unicycle(x0, y0, th0, v, w, dt * s / nsub)
        if clearance.body_hits(
            clearance.body_gap(x, y, th, radius, footprint, V, 0.0, static, dboxes[i], dcircles[i]), footprint
        ):
            hit = True
            break
    poses[i, 0] = x
    poses[i, 1] = y
    poses[i, 2] = th
    observe_one(i, params, angles, state, sensed, static, target)
    true_min = min_range[i]
    d = math.hypot(tgt[i, 0] - x, tgt[i, 1] - y)
    reached = (not hit) and d <= params[P_REACH]
    # paper Eqs. 4-6, r_scan, and the terminal terms
    r_dis = weights[W_DIS] / (d + weights[W_LAMBDA])
    goal_angle = math.atan2(tgt[i, 1] - y, tgt[i, 0] - x)
    r_angle = -weights[W_ANGLE] * abs(K.wrap_angle(goal_angle - th))
    r_action = weights[W_ACTION] * (v - abs(w))
    r_scan = -weights[W_SCAN] if true_min < weights[W_SCAN_THR] else 0.0
    r_prog = weights[W_PROGRESS] * (d_prev - d)
    r_term = 0.0
    if hit:
        r_term = -weights[W_COLLISION]
    elif reached:
        r_term = weights[W_REACH]
    terms[i, TERM_DIS] = r_dis
    terms[i, TERM_ANGLE] = r_angle
    terms[i, TERM_ACTION] = r_action
    terms[i, TERM_SCAN] = r_scan
    terms[i, TERM_PROGRESS] = r_prog
    terms[i, TERM_TERMINAL] = r_term
    reward[i] = r_dis + r_angle + r_action + r_scan + r_prog + r_term
    collision[i] = hit
    success[i] = reached
    terminated[i] = hit or reached
    truncated[i] = (not terminated[i]) and steps[i] >= limits[i]


@njit(cache=True, parallel=True)
def _step_parallel(
    act: np.ndarray,
    params: np.ndarray,
    weights: np.ndarray,
    angles: np.ndarray,
    state: EnvState,
    sensed: Sensed,
    outcome: Outcome,
    static: StaticScene,
    moving: MovingObstacles,
    target: TargetShape,
    footprint: np.ndarray,
) -> None:
    for i in prange(act.shape[0]):
        step_one(i, act, params, weights, angles, state, sensed, outcome, static, moving, target, footprint)


@njit(cache=True)
def step_batch(
    act: np.ndarray,
    params: np.ndarray,
    weights: np.ndarray,
    angles: np.ndarray,
    x: tuple,
    y: tuple,
    r: tuple,
    s: tuple,
    m: tuple,
    t: tuple,
    footprint: np.ndarray,
) -> None:
    """Step every env once (see :func:`step_one`), envs spread over the thread pool; the bundles as plain tuples."""
    state, sensed, outcome = EnvState(*x), Sensed(*y), Outcome(*r)
    _step_parallel(
        act,
        params,
        weights,
        angles,
        state,
        sensed,
        outcome,
        StaticScene(*s),
        MovingObstacles(*m),
        TargetShape(*t),
        footprint,
    )


@njit(cache=True)
def step_batch_serial(
    act: np.ndarray,
    params: np.ndarray,
    weights: np.ndarray,
    angles: np.ndarray,
    x: tuple,
    y: tuple,
    r: tuple,
    s: tuple,
    m: tuple,
    t: tuple,
    footprint: np.ndarray,
) -> None:
    """:func:`step_batch` in this thread (faster for a few envs)."""
    state, sensed, outcome = EnvState(*x), Sensed(*y), Outcome(*r)
    static, moving, target = StaticScene(*s), MovingObstacles(*m), TargetShape(*t)
    for i in range(act.shape[0]):
        step_one(i, act, params, weights, angles, state, sensed, outcome, static, moving, target, footprint)
