"""Dynamic Window Approach local planner in the style of ROS dwa_local_planner.

Each control cycle: the dynamic window around the current (v, w) (acceleration limits over ``sim_period_s``),
``vx_samples x vth_samples`` constant-velocity rollouts over ``sim_time_s``, scored by critics:

* obstacle: ``occdist_scale * max costmap cost`` under the rollout; a rollout through a cell >= INSCRIBED, or
  off the map, is invalid;
* path distance: ``0.5 * path_distance_bias * d`` (m) from the rollout's end to the global path, measured by a
  wavefront over the local costmap (as ROS's MapGrid), and the same for the forward point
  (``forward_point_distance_m`` ahead of the end, the alignment critic);
* goal distance: ``0.5 * goal_distance_bias * d`` (m) from the end (and the forward point) to the local goal, the
  last path point inside the local window, by wavefront;
* oscillation: once the robot turns one way (or drives one direction) the opposite is forbidden until it has
  moved ``oscillation_reset_dist_m`` or turned ``oscillation_reset_angle_rad``;
* backward: ``backward_penalty`` per m/s of reverse speed (not in ROS; 0 makes it ROS's behaviour).

Rollouts and critics for all samples run in one compiled kernel;
:func:`hybridnav.planning.reference.score_samples_reference` is the same computation one sample at a time in plain
Python, which a test holds equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from hybridnav.config import ConfigError
from hybridnav.geometry import wrap_angle
from hybridnav.planning.astar import densify
from hybridnav.planning.costmap import INSCRIBED, LETHAL, NO_INFORMATION, Costmap
from hybridnav.planning.outline import outline_cost
from hybridnav.planning.wavefront import UNREACHABLE, local_maps
from hybridnav.robot import TURTLEBOT3_BURGER
from hybridnav.types import Pose2D, Twist

_NO_DYNAMIC = np.zeros((0, 5))
_TB3 = TURTLEBOT3_BURGER.body

#: tracked obstacles faster than this (m/s) are kept at ``dynamic_margin_m``; slower ones (an object the map does
#: not have, such as the target itself) only may not be run into
MOVING_MPS = 0.1

#: the critics' weights vector of :func:`score_samples` (:meth:`DWAPlanner.weights`), by slot
(
    CRIT_PATH,  # path_distance_bias
    CRIT_GOAL,  # goal_distance_bias
    CRIT_OCC,  # occdist_scale
    CRIT_FORWARD_M,  # forward_point_distance_m (0 near the goal: the rollout's end alone)
    CRIT_BACKWARD,  # backward_penalty per m/s of reverse speed
    CRIT_RADIUS_M,  # robot_radius_m, for the moving-obstacle critic
    CRIT_DYN_COLLISION,  # dynamic_collision_cost
    CRIT_DYN_SCALE,  # dynamic_scale
    CRIT_DYN_MARGIN_M,  # dynamic_margin_m
    N_CRITICS,
) = range(10)
#: the oscillation critic's flags (1 = that sign is forbidden until the robot has moved or turned enough)
FORBID_TURN_LEFT, FORBID_TURN_RIGHT, FORBID_FORWARD, FORBID_BACKWARD, N_FORBID = range(5)


@dataclass(frozen=True)
class DWAConfig:
    """DWA parameters; defaults from the TurtleBot3 Burger configuration where it has them."""

    #: the velocity limits and the radius below are the robot's (ClassicalNavigator sets them from its RobotConfig)
    max_vel_x_mps: float = _TB3.max_v_mps
    min_vel_x_mps: float = _TB3.min_v_mps
    max_vel_theta_radps: float = _TB3.max_w_radps
    acc_lim_x_mps2: float = 2.5
    acc_lim_theta_radps2: float = 3.2
    vx_samples: int = 20
    vth_samples: int = 40
    sim_time_s: float = 1.5
    #: rollout step (s)
    sim_step_s: float = 0.1
    #: the period the dynamic window is computed over (the controller period)
    sim_period_s: float = 0.1
    path_distance_bias: float = 32.0
    goal_distance_bias: float = 20.0
    occdist_scale: float = 0.02
    forward_point_distance_m: float = 0.325
    oscillation_reset_dist_m: float = 0.05
    oscillation_reset_angle_rad: float = 0.2
    backward_penalty: float = 100.0
    #: the robot's radius for the moving-obstacle critic (m): a polygon's circumscribed radius
    robot_radius_m: float = _TB3.radius_m
    #: a polygon footprint [[x, y], ...] (robot frame, m, padded as the costmap's inscribed zone is); None: a
    #: circle. Where a rollout's centre cell costs at least the costmap's circumscribed cost, the cells under the
    #: footprint's outline are checked, as Nav2 does: a lethal one ends the rollout, the costliest is the
    #: obstacle critic's cost
    footprint: tuple[tuple[float, float], ...] | None = None
    #: the body's own outline (unpadded but for half a cell's diagonal; ``ClassicalConfig.escape_keeps_body_clear``);
    #: set, a rollout that starts with the padded outline on a lethal cell (escaping it) may not bring this one onto
    #: a lethal cell (a long body turning on the spot against a wall). None: an escaping rollout is not checked
    #: until the padded outline is clear
    body_footprint: tuple[tuple[float, float], ...] | None = None
    #: a rollout that meets a predicted moving obstacle costs this, scaled by how early it meets it
    dynamic_collision_cost: float = 500.0
    #: and one passing within ``dynamic_margin_m`` of one that moves (faster than ``MOVING_MPS``) costs up to
    #: ``dynamic_scale`` (docs/classical.md says how 50 was chosen)
    dynamic_scale: float = 50.0
    dynamic_margin_m: float = 0.3
    #: half the side of the square local window around the robot (m)
    local_window_m: float = 1.6
    #: standing still is a trajectory like the others (ROS's DWA); False: it is never chosen away from the goal, so
    #: a robot that can only creep forward or back out does, and one that can do nothing says so (no valid trajectory)
    allow_standstill: bool = True

    def __post_init__(self) -> None:
        if self.vx_samples < 1 or self.vth_samples < 1 or self.sim_time_s <= 0 or self.sim_step_s <= 0:
            raise ConfigError("dwa needs vx_samples, vth_samples >= 1 and positive sim_time_s, sim_step_s")
        if self.min_vel_x_mps > self.max_vel_x_mps:
            raise ConfigError("dwa.min_vel_x_mps must be <= max_vel_x_mps")


def dynamic_window(cfg: DWAConfig, v0: float, w0: float) -> tuple[np.ndarray, np.ndarray]:
    """The sampled linear (m/s) and angular (rad/s) velocities reachable within one ``sim_period_s``."""
    dv = cfg.acc_lim_x_mps2 * cfg.sim_period_s
    dw = cfg.acc_lim_theta_radps2 * cfg.sim_period_s
    v_lo = max(cfg.min_vel_x_mps, v0 - dv)
    v_hi = min(cfg.max_vel_x_mps, v0 + dv)
    w_lo = max(-cfg.max_vel_theta_radps, w0 - dw)
    w_hi = min(cfg.max_vel_theta_radps, w0 + dw)
    if v_lo > v_hi:  # the current velocity is outside the limits: come back towards them
        v_lo = v_hi = min(max(v0, cfg.min_vel_x_mps), cfg.max_vel_x_mps)
    if w_lo > w_hi:
        w_lo = w_hi = min(max(w0, -cfg.max_vel_theta_radps), cfg.max_vel_theta_radps)
    vs = np.linspace(v_lo, v_hi, cfg.vx_samples) if cfg.vx_samples > 1 else np.array([v_hi])
    ws = np.linspace(w_lo, w_hi, cfg.vth_samples) if cfg.vth_samples > 1 else np.array([0.0])
    # stopping and driving straight stay possible: the sample nearest 0 becomes 0 when the window holds 0
    for arr, lo, hi in ((vs, v_lo, v_hi), (ws, w_lo, w_hi)):
        if lo <= 0.0 <= hi:
            arr[int(np.argmin(np.abs(arr)))] = 0.0
    return vs, ws


@njit(cache=True)
def _best(costs: np.ndarray) -> int:
    """Index of the smallest non-negative cost (the first on ties), -1 when all are invalid (< 0)."""
    k = -1
    best = np.inf
    for q in range(costs.shape[0]):
        c = costs[q]
        if c >= 0.0 and c < best:
            best = c
            k = q
    return k


@njit(cache=True, inline="always")
def _lookup(dmap: np.ndarray, x: float, y: float, ox: float, oy: float, res: float, j0: int, i0: int) -> float:
    i = int(math.floor((x - ox) / res)) - i0
    j = int(math.floor((y - oy) / res)) - j0
    if j < 0 or i < 0 or j >= dmap.shape[0] or i >= dmap.shape[1]:
        return UNREACHABLE
    d: float = dmap[j, i]
    return d


class LocalMaps(NamedTuple):
    """What the rollouts are scored on: the costmap and the wavefront distances around the robot."""

    #: (h, w) uint8 the costmap's cells
    cost: np.ndarray
    #: the costmap's origin (m, map frame) and cell size (m)
    ox: float
    oy: float
    res: float
    #: distances (cells) to the global path and to the local goal in the local window (:func:`local_maps`)
    path_map: np.ndarray
    goal_map: np.ndarray
    #: the window's lower-left cell (row, column) in the costmap
    j0: int
    i0: int


class Body(NamedTuple):
    """The robot's body as the rollouts check it."""

    #: (n, 2) a polygon footprint in the robot frame (m); (0, 2) for a circle
    fp: np.ndarray
    #: where the centre's cell costs this much or more, the polygon's outline is checked (:func:`outline_cost`)
    circ_cost: int
    #: the robot starts inside the inscribed zone (a rollout may then cross it on its way out, never re-enter it)
    start_inscribed: bool
    #: its outline starts on a lethal cell (a rollout may leave, never re-enter one)
    start_outline_hit: bool
    #: (m, 2) the body's own outline, checked while escaping (:attr:`DWAConfig.body_footprint`); (0, 2): not
    body: np.ndarray


@njit(cache=True, inline="always")
def obstacle_critic(worst: int, weights: np.ndarray) -> float:
    """The obstacle critic (BaseObstacle): the costliest cell the rollout crossed, weighted."""
    return float(weights[CRIT_OCC] * worst)


@njit(cache=True, inline="always")
def backward_critic(v: float, weights: np.ndarray) -> float:
    """The reverse-driving critic: its speed backwards (m/s), weighted."""
    return float(weights[CRIT_BACKWARD] * (-v)) if v < 0.0 else 0.0


@njit(cache=True, inline="always")
def moving_obstacle_critic(clear: float, weights: np.ndarray) -> float:
    """The moving-obstacle margin critic: how far inside ``weights[CRIT_DYN_MARGIN_M]`` the rollout passed a
    moving obstacle (m), scaled by ``weights[CRIT_DYN_SCALE]`` (its collision cost is added where it is found)."""
    margin = weights[CRIT_DYN_MARGIN_M]
    return float(weights[CRIT_DYN_SCALE] * (margin - clear) / margin) if clear < margin else 0.0


@njit(cache=True, inline="always")
def forbidden(forbid: np.ndarray, v: float, om: float) -> bool:
    """The oscillation critic: whether the sample (v, om) turns or drives the way ``forbid``'s flags rule out."""
    if (forbid[FORBID_TURN_LEFT] > 0 and om > 1e-9) or (forbid[FORBID_TURN_RIGHT] > 0 and om < -1e-9):
        return True
    return (forbid[FORBID_FORWARD] > 0 and v > 1e-9) or (forbid[FORBID_BACKWARD] > 0 and v < -1e-9)


@njit(cache=True)
def score_samples(
    x: float,
    y: float,
    th: float,
    vs: np.ndarray,
    ws: np.ndarray,
    n_steps: int,
    dt: float,
    maps: LocalMaps,
    body: Body,
    weights: np.ndarray,
    forbid: np.ndarray,
    dyn: np.ndarray,
    out: np.ndarray,
) -> None:
    """Roll out every (v, w) pair from the pose (x, y, th) (map frame, m, rad) for ``n_steps`` of ``dt`` s and
    write its total cost into ``out`` (len(vs) * len(ws)), -1 if invalid.

    ``weights`` (N_CRITICS,): the critics' weights by their ``CRIT_*`` slots; ``forbid`` (N_FORBID,): the
    oscillation critic's ``FORBID_*`` flags; ``dyn`` (D, 5) = predicted moving obstacles [x, y, vx, vy, r] (map
    frame, m, m/s)."""
    cost, ox, oy, res = maps.cost, maps.ox, maps.oy, maps.res
    path_map, goal_map, j0, i0 = maps.path_map, maps.goal_map, maps.j0, maps.i0
    fp, circ_cost = body.fp, body.circ_cost
    h, w = cost.shape
    nw = ws.shape[0]
    cth = math.cos(th)
    sth = math.sin(th)
    for a in range(vs.shape[0]):
        v = vs[a]
        for b in range(nw):
            om = ws[b]
            k = a * nw + b
            if forbidden(forbid, v, om):
                out[k] = -1.0
                continue
            px = x
            py = y
            worst = 0
            ok = True
            escaping = body.start_inscribed
            fp_escaping = body.start_outline_hit
            dyn_pen = 0.0
            clear = 1e9
            # sin/cos of th + om * s * dt by rotating one step at a time (the exact arc, no trig per step)
            cs = cth
            sn = sth
            cstep = math.cos(om * dt)
            sstep = math.sin(om * dt)
            for s in range(1, n_steps + 1):
                t = s * dt
                cs, sn = cs * cstep - sn * sstep, sn * cstep + cs * sstep
                if abs(om) > 1e-9:
                    px = x + v / om * (sn - sth)
                    py = y - v / om * (cs - cth)
                else:
                    px = x + v * t * cth
                    py = y + v * t * sth
                ci = int(math.floor((px - ox) / res))
                cj = int(math.floor((py - oy) / res))
                if ci < 0 or cj < 0 or ci >= w or cj >= h:
                    ok = False
                    break
                c = cost[cj, ci]
                if c == NO_INFORMATION:
                    c = LETHAL - 2
                if c >= INSCRIBED:
                    # starting inside the inscribed zone, a rollout may cross it on its way out, never re-enter
                    if not (escaping and c < LETHAL):
                        ok = False
                        break
                else:
                    escaping = False
                if fp.shape[0] > 0 and c >= circ_cost:
                    fc = outline_cost(px, py, cs, sn, fp, cost, ox, oy, res)
                    if fc >= LETHAL:
                        if not fp_escaping or (
                            body.body.shape[0] > 0
                            and outline_cost(px, py, cs, sn, body.body, cost, ox, oy, res) >= LETHAL
                        ):
                            ok = False
                            break
                    else:
                        fp_escaping = False
                        c = max(int(c), fc)
                worst = max(worst, int(c))
                if dyn_pen == 0.0:
                    for q in range(dyn.shape[0]):
                        gap = math.hypot(px - dyn[q, 0] - dyn[q, 2] * t, py - dyn[q, 1] - dyn[q, 3] * t)
                        gap -= dyn[q, 4] + weights[CRIT_RADIUS_M]
                        if gap < 0.0:
                            dyn_pen = weights[CRIT_DYN_COLLISION] * (n_steps - s + 1) / n_steps
                        if dyn[q, 2] * dyn[q, 2] + dyn[q, 3] * dyn[q, 3] > MOVING_MPS * MOVING_MPS:
                            clear = min(clear, gap)
            if not ok:
                out[k] = -1.0
                continue
            # the path and goal critics (DWB's PathDist and GoalDist): the rollout's end and a point
            # weights[CRIT_FORWARD_M] ahead of it, by their wavefront distances to the path and to the local goal
            # (written out here rather than called: this loop is the kernel's hot path)
            pd = _lookup(path_map, px, py, ox, oy, res, j0, i0)
            gd = _lookup(goal_map, px, py, ox, oy, res, j0, i0)
            if pd >= UNREACHABLE or gd >= UNREACHABLE:
                out[k] = -1.0
                continue
            fwd = weights[CRIT_FORWARD_M]
            fx = px + fwd * cs
            fy = py + fwd * sn
            fpd = _lookup(path_map, fx, fy, ox, oy, res, j0, i0)
            fgd = _lookup(goal_map, fx, fy, ox, oy, res, j0, i0)
            if fpd >= UNREACHABLE:
                fpd = pd + fwd / res
            if fgd >= UNREACHABLE:
                fgd = gd + fwd / res
            total = 0.5 * weights[CRIT_PATH] * (pd + fpd) * res + 0.5 * weights[CRIT_GOAL] * (gd + fgd) * res
            total += obstacle_critic(worst, weights)
            if v < 0.0:
                total += backward_critic(v, weights)
            total += dyn_pen
            if clear < weights[CRIT_DYN_MARGIN_M]:
                total += moving_obstacle_critic(clear, weights)
            out[k] = total


@dataclass
class DWAResult:
    """The chosen command (None when every sample is invalid) and what the cycle looked at."""

    twist: Twist | None
    costs: np.ndarray
    vs: np.ndarray
    ws: np.ndarray
    local_goal: np.ndarray | None


class DWAPlanner:
    """The DWA controller: ``command(pose, twist, path, costmap)`` -> :class:`DWAResult`."""

    def __init__(self, config: DWAConfig | None = None) -> None:
        self.config = config or DWAConfig()
        fp = self.config.footprint
        self._footprint = np.ascontiguousarray(np.asarray(fp if fp else np.zeros((0, 2)), dtype=np.float64))
        bf = self.config.body_footprint
        self._body = np.ascontiguousarray(np.asarray(bf if bf else np.zeros((0, 2)), dtype=np.float64))
        self._forbid = np.zeros(N_FORBID)
        self._osc_origin: tuple[float, float, float] | None = None
        self._weights: np.ndarray | None = None

    def reset(self) -> None:
        self._forbid[:] = 0
        self._osc_origin = None

    def weights(self) -> np.ndarray:
        """The critic weights vector of :func:`score_samples` (a fresh copy)."""
        if self._weights is None:
            self._weights = self._weight_vector()
        return self._weights.copy()

    def _weight_vector(self) -> np.ndarray:
        c = self.config
        w = np.zeros(N_CRITICS)
        w[CRIT_PATH] = c.path_distance_bias
        w[CRIT_GOAL] = c.goal_distance_bias
        w[CRIT_OCC] = c.occdist_scale
        w[CRIT_FORWARD_M] = c.forward_point_distance_m
        w[CRIT_BACKWARD] = c.backward_penalty
        w[CRIT_RADIUS_M] = c.robot_radius_m
        w[CRIT_DYN_COLLISION] = c.dynamic_collision_cost
        w[CRIT_DYN_SCALE] = c.dynamic_scale
        w[CRIT_DYN_MARGIN_M] = c.dynamic_margin_m
        return w

    def prepare(
        self, pose: Pose2D, path: np.ndarray, cm: Costmap
    ) -> tuple[np.ndarray, np.ndarray, int, int, np.ndarray | None]:
        """Local window, the path and goal wavefront maps over it, and the local goal."""
        res = cm.resolution
        half = self.config.local_window_m
        h, w = cm.shape
        cj, ci = cm.world_to_cell(pose.x, pose.y)
        r = int(math.ceil(half / res))
        j0, j1 = max(0, cj - r), min(h, cj + r + 1)
        i0, i1 = max(0, ci - r), min(w, ci + r + 1)
        # the path from its point nearest the robot, densified to cells, while inside the window
        d = np.hypot(path[:, 0] - pose.x, path[:, 1] - pose.y)
        k0 = int(np.argmin(d))
        dense = densify(path[k0:], 0.5 * res)
        path_map, goal_map, last = local_maps(cm.cost, dense, cm.origin[0], cm.origin[1], res, j0, j1, i0, i1)
        if last < 0:
            return np.full((1, 1), UNREACHABLE), np.full((1, 1), UNREACHABLE), j0, i0, None
        return path_map, goal_map, j0, i0, dense[last]

    def command(
        self, pose: Pose2D, twist: Twist, path: np.ndarray, cm: Costmap, dynamic: np.ndarray | None = None
    ) -> DWAResult:
        """Score the dynamic window around ``twist`` from ``pose`` (map frame) and pick the cheapest command;
        ``dynamic`` (D, 5) are predicted moving obstacles [x, y, vx, vy, r]."""
        cfg = self.config
        self._update_oscillation(pose)
        vs, ws = dynamic_window(cfg, twist.v, twist.w)
        path_map, goal_map, j0, i0, local_goal = self.prepare(pose, path, cm)
        costs = np.empty(len(vs) * len(ws))
        n_steps = max(1, int(round(cfg.sim_time_s / cfg.sim_step_s)))
        weights = self.weights()
        goal = path[-1]
        if math.hypot(goal[0] - pose.x, goal[1] - pose.y) < cfg.forward_point_distance_m + cfg.sim_time_s * max(
            abs(twist.v), 0.05
        ):
            # close to the goal a point ahead of the robot overshoots it and cancels the goal critic; as ROS
            # does for alignment, score the rollout's end alone
            weights[CRIT_FORWARD_M] = 0.0
        sj, si = cm.world_to_cell(pose.x, pose.y)
        start_cost = int(cm.cost[sj, si]) if cm.in_bounds(sj, si) else LETHAL
        start_inscribed = INSCRIBED <= start_cost < LETHAL
        fp = self._footprint
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        start_outline_hit = bool(
            len(fp) > 0 and outline_cost(pose.x, pose.y, ct, st, fp, cm.cost, *cm.origin, cm.resolution) >= LETHAL
        )
        maps = LocalMaps(cm.cost, float(cm.origin[0]), float(cm.origin[1]), float(cm.resolution), path_map, goal_map,
                         int(j0), int(i0))  # fmt: skip
        circ = int(cm.circumscribed_cost if len(fp) > 0 else INSCRIBED)
        body = Body(fp, circ, start_inscribed, start_outline_hit, self._body)
        dyn = _NO_DYNAMIC if dynamic is None else np.ascontiguousarray(dynamic, dtype=np.float64)
        score_samples(pose.x, pose.y, pose.theta, vs, ws, n_steps, cfg.sim_step_s, maps, body, weights, self._forbid,
                      dyn, costs)  # fmt: skip
        if not cfg.allow_standstill:
            still = np.flatnonzero((np.abs(vs) < 1e-9)[:, None] & (np.abs(ws) < 1e-9)[None, :])
            costs[still] = -1.0
        k = _best(costs)
        if k < 0:
            return DWAResult(None, costs, vs, ws, local_goal)
        choice = Twist(float(vs[k // len(ws)]), float(ws[k % len(ws)]))
        self._set_oscillation(pose, choice)
        return DWAResult(choice, costs, vs, ws, local_goal)

    def _update_oscillation(self, pose: Pose2D) -> None:
        if self._osc_origin is None:
            return
        x, y, th = self._osc_origin
        turned = abs(wrap_angle(pose.theta - th))
        if math.hypot(pose.x - x, pose.y - y) > self.config.oscillation_reset_dist_m or (
            turned > self.config.oscillation_reset_angle_rad
        ):
            self.reset()

    def _set_oscillation(self, pose: Pose2D, cmd: Twist) -> None:
        """After turning in place one way, forbid the other way (and likewise for driving direction) until reset."""
        changed = False
        f = self._forbid
        if abs(cmd.v) < 0.02:
            if cmd.w > 0.05 and not f[FORBID_TURN_RIGHT]:
                f[FORBID_TURN_RIGHT] = 1
                changed = True
            elif cmd.w < -0.05 and not f[FORBID_TURN_LEFT]:
                f[FORBID_TURN_LEFT] = 1
                changed = True
        if cmd.v > 0.02 and not f[FORBID_BACKWARD]:
            f[FORBID_BACKWARD] = 1
            changed = True
        elif cmd.v < -0.02 and not f[FORBID_FORWARD]:
            f[FORBID_FORWARD] = 1
            changed = True
        if changed and self._osc_origin is None:
            self._osc_origin = (pose.x, pose.y, pose.theta)
