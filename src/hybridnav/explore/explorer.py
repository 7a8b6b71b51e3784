"""Frontier exploration: the simulated robot maps a world it has never seen, on its own.

Each control period the LiDAR scan and the wheel odometry (with slip) go to the SLAM mapper
(:class:`~hybridnav.slam.mapper.Mapper`, the one ``hybridnav slam build`` runs); the robot's pose is the one SLAM
estimates (the last keyframe's optimized pose and the odometry since), never the simulator's. Every ``refresh_s``
the map so far is rendered, the frontiers (known free cells beside never-observed ones) are found, and the nearest
reachable one by the wavefront over the built map's costmap becomes the goal of the classical navigator (A* +
DWA, :class:`~hybridnav.navigation.classical.ClassicalNavigator`) planning on that built map. It ends when no
reachable frontier remains, at the time limit, or on a fault (collision, a LiDAR that sees nothing, SLAM losing
track); in every case the map of what was mapped is finished (the graph optimized, every scan matched to the final
map) and written.

Frames: the built map's frame is where SLAM started (the robot's start pose is its origin); the simulator's world
frame differs from it by the exploration's start pose, which the scores use as the one transform between the two
(no fitting): SLAM's drift counts against it.

What is measured against the world (the simulator's truth, never shown to the robot):

- ``mapped_share``: the share of the world's free area, the free cells whose 8 neighbours are free too in the
  static map (0.05 m) and that are connected to the start, that the written map holds as free;
- ``ate_m``: the RMS position error of every scan's pose in the written map against the true poses;
- ``map_match``: the world's surface cells (occupied cells beside free ones) within one cell of an occupied cell
  of the written map (``complete``), and the reverse (``precise``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.explore.config import ExploreConfig, ExploreResult
from hybridnav.explore.drive import kidnap, remove_target
from hybridnav.explore.frontiers import (
    Frontier,
    cell_xy,
    excluded_cells,
    find_frontiers,
    free_ends,
    live_classes,
    on_frontier,
    passable_seed,
    scan_points,
)
from hybridnav.explore.recording import Recording
from hybridnav.explore.score import world_free_area
from hybridnav.explore.tracking import Tracking

log = logging.getLogger(__name__)

#: returns the progress callback is handed
Progress = Callable[[dict[str, Any]], None]


def grid_world_of(grid: Any, name: str) -> Any:
    """A live map as the world the navigator plans on: occupied 100, free 0, never observed -1 (unknown)."""
    from hybridnav.world.maps import OccupancyGrid, grid_world

    free, occ, _ = live_classes(grid.probability)
    data = np.full(grid.probability.shape, -1, np.int8)
    data[free] = 0
    data[occ] = 100
    og = OccupancyGrid(data, grid.resolution, (grid.origin[0], grid.origin[1], 0.0), source=name)
    return grid_world(og, name)


def _nav_config(cfg: ExploreConfig, env_cfg: Any) -> Any:
    """The classical navigator's settings for exploring: no target object to drive up to (every return near the
    goal is an obstacle); a wider padding than in evaluation (the pose comes from SLAM, the map is being made); with
    ``never_reverse``, the DWA's window starts at 0 m/s and a back-up recovery waits instead."""
    from hybridnav.navigation.classical import ClassicalConfig

    nav = ClassicalConfig(track_moving=False, replan_period_s=1.0, goal_ignore_radius_m=0.0, footprint_padding_m=0.05)
    if cfg.never_reverse:
        _, v_max, w_max = env_cfg.robot_config().body.limits
        nav = dataclasses.replace(nav, planner_limits=(0.0, v_max, w_max), backup_speed_mps=0.0)
    return nav


class _SlamPose:
    """The navigator's pose source during exploration: the pose SLAM estimates, handed in as the observation."""

    def reset(self, pose: Any, rng: np.random.Generator) -> None:
        return None

    def estimate(self, pose: Any, velocity: Any, dt: float, scan: Any = None) -> Any:
        return pose


def explore(
    map_name: str,
    robot: str | None = None,
    seed: int = 0,
    config: ExploreConfig | None = None,
    progress: Progress | None = None,
    report_s: float = 2.0,
    start_pose: tuple[float, float, float] | None = None,
) -> ExploreResult:
    """Explore ``map_name`` (a built-in world or a map file) with ``robot`` (a profile; None: the TurtleBot3
    Burger) from the seeded episode's start, until no reachable frontier remains or ``config.minutes``; see the
    module docstring. ``progress`` is called every ``report_s`` wall seconds. ``start_pose`` (x, y, yaw; world
    frame, m and rad): where the robot is put down (None: the seeded episode's start); a pose inside an obstacle is
    a ``ConfigError``."""
    ex = _Explorer(map_name, robot, seed, config or ExploreConfig(), start_pose)
    try:
        reason = ex.run(progress, report_s)
    except KeyboardInterrupt:  # Ctrl-C (or SIGTERM, from the command line): the map so far, as slam build does
        reason = f"interrupted at t = {ex.t:.1f} s"
    return ex.finish(reason, progress)


class _Explorer:
    """One exploration's state: the simulator, the mapper, the navigator on the map being built, the goal."""

    def __init__(
        self, map_name: str, robot: str | None, seed: int, cfg: ExploreConfig,
        start_pose: tuple[float, float, float] | None,
    ) -> None:  # fmt: skip
        from hybridnav.envs.config import robot_env_config, with_lidar_noise
        from hybridnav.envs.nav import NavEnv
        from hybridnav.explore.drive import SENSOR_BEAMS
        from hybridnav.navigation.classical import ClassicalNavigator
        from hybridnav.planning.localization import OdometryPose
        from hybridnav.slam.config import SlamConfig
        from hybridnav.slam.live_render import LiveRender
        from hybridnav.slam.logs import DriveBuilder
        from hybridnav.slam.mapper import Mapper
        from hybridnav.types import Pose2D, Twist
        from hybridnav.world.registry import load_map

        self.map_name, self.robot, self.seed, self.cfg = map_name, robot, seed, cfg
        world = load_map(map_name)
        if not cfg.with_moving_obstacles:
            world = dataclasses.replace(world, moving=())
        env_cfg = with_lidar_noise(robot_env_config(map_name, robot, SENSOR_BEAMS.get(robot, 360)), cfg.lidar_noise_m)
        self.env = env = NavEnv(config=env_cfg, world=world)
        self.rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        self.sim = sim = env.sim
        if not cfg.with_target:
            remove_target(sim)
        if start_pose is not None:
            try:
                sim.place(0, start_pose, None)
            except ValueError as e:
                raise ConfigError(f"explore --start: {e}; put the robot down on free floor") from None
        self.world = sim.world
        self.lc = lc = env.config.lidar
        body = env.config.robot_config().body
        if lc.max_range_m <= body.circumscribed_radius_m + 0.05:
            raise ConfigError(f"explore: the LiDAR of {robot or 'turtlebot3_burger'} reaches {lc.max_range_m:g} m, "
                              f"no farther than its body ({body.circumscribed_radius_m:.2f} m): it cannot map the "
                              "world around it; give the profile's lidar a max_range_m beyond the body")  # fmt: skip
        self.start = sim.poses[0].astype(float).copy()
        self.slam_cfg = SlamConfig(max_range_m=min(lc.max_range_m, SlamConfig().max_range_m))
        self.mapper = Mapper(self.slam_cfg)
        # the live map, cast incrementally: a loop closure recasts the keyframes it moved, a bounded number per
        # refresh, so the map's cost does not grow with the building
        self.live_render = LiveRender(self.slam_cfg, reversible=True, max_recast=cfg.max_recast)
        self.odo = OdometryPose(slip_v=cfg.odometry_slip, slip_w=cfg.odometry_slip)
        self.odo.reset(Pose2D(0.0, 0.0, 0.0), self.rng)
        self.nav_cfg = _nav_config(cfg, env_cfg)
        self.nav: ClassicalNavigator | None = None
        self.angles = np.asarray(sim.angles, float)
        self.mount = (float(lc.mount_x_m), float(lc.mount_y_m))
        self.builder = DriveBuilder(f"exploration of {map_name}")
        self.builder.range_max, self.builder.range_min = lc.max_range_m, lc.min_range_m
        self.truth: list[np.ndarray] = []
        self.live: list[np.ndarray] = []
        self.scan_points: list[np.ndarray] = []
        self.free_pts: list[np.ndarray] = []
        self.odoms: list[np.ndarray] = []
        # a ray that returned nothing saw free space to the LiDAR's range: mapped as free to nine tenths of it
        self.free_len = cfg.missing_ray_fraction * min(lc.max_range_m, self.slam_cfg.max_range_m)
        area, area_origin = world_free_area(self.world, 0.05, (float(self.start[0]), float(self.start[1])))
        self.rec = Recording(cfg.frame_every_s, area, area_origin)
        self.blacklist: list[tuple[float, float]] = []
        self.frontiers: list[Frontier] = []
        self.goal: tuple[float, float] | None = None
        self.goal_best, self.goal_since = math.inf, 0.0
        self.last_refresh = -math.inf
        self.last_seen_t = 0.0
        self.track = Tracking(cfg, self.mapper, self.slam_cfg, self.free_len > 0)
        self.events = self.track.events
        self.homing = False
        self.home_failed = False
        self.reversed_m = 0.0
        self.travelled = self.t = 0.0
        self.n_goals = self.n_given_up = 0
        self.vel = Twist(0.0, 0.0)
        self.kidnapped = False
        self.t_wall = time.perf_counter()

    def run(self, progress: Progress | None, report_s: float) -> str:
        """Sense, map, choose frontiers and drive until a reason to stop; returns it."""
        last_report = self.t_wall
        limit_s = 60.0 * self.cfg.minutes
        clock, timing = time.perf_counter, self.rec.timing
        while True:
            t0 = clock()
            ranges, est, why = self._sense()
            t1 = clock()
            if why is None:
                why = self._refresh(est)
            t2 = clock()
            timing["sense_s"] += t1 - t0
            timing["refresh_s"] += t2 - t1
            if why is not None:
                return why
            self._watch_goal(est)
            if self.t >= limit_s:
                return f"time limit ({self.cfg.minutes:g} min) with frontiers left"
            why = self._drive(ranges, est)
            now = clock()
            timing["drive_s"] += now - t2
            self.rec.cost(self.t, len(self.mapper.keyframes), now - self.t_wall)
            if why is not None:
                return why
            if progress is not None and now - last_report >= report_s:
                last_report = now
                progress({"t": self.t, "limit_s": limit_s, "mapped_share": self.rec.share,
                          "keyframes": len(self.mapper.keyframes), "frontiers": len(self.frontiers),
                          "wall_s": now - self.t_wall})  # fmt: skip

    def _sense(self) -> tuple[np.ndarray, np.ndarray, str | None]:
        """This period's scan and odometry into the mapper; the scan, SLAM's pose now and a reason to stop."""
        from hybridnav.types import Pose2D

        sim, lc, cfg, m = self.sim, self.lc, self.cfg, self.mapper
        t = self.t
        odom = (
            self.odo.estimate(Pose2D(*sim.poses[0]), self.vel, self.env.config.dt_s).as_array()
            if t > 0
            else np.zeros(3)
        )
        ranges = np.asarray(sim.scans[0], float)
        pts = scan_points(ranges, self.angles, lc.min_range_m, self.slam_cfg.max_range_m, self.mount)
        i = len(self.builder.times)
        self.builder.add(t, ranges, self.angles, (float(odom[0]), float(odom[1]), float(odom[2])))
        self.odoms.append(odom)
        self.scan_points.append(pts)
        self.free_pts.append(free_ends(ranges, self.angles, lc.max_range_m, self.free_len, self.mount))
        self.truth.append(sim.poses[0].astype(float).copy())
        why, found = self.track.scan(t, i, odom, pts)
        if found:  # tracking is back: the goal is chosen again on the map from where the robot now is
            self.goal, self.last_refresh = None, -math.inf
        est = m.pose_now(odom)
        self.live.append(est)
        if why is not None:
            return ranges, est, why
        if len(pts) >= self.slam_cfg.min_points or self.free_len > 0:
            self.last_seen_t = t
        elif t - self.last_seen_t >= cfg.blind_s:
            return ranges, est, (f"the LiDAR saw fewer than {self.slam_cfg.min_points} returns within "
                                 f"{self.slam_cfg.max_range_m} m for {cfg.blind_s:g} s (to t = {t:.1f} s): nothing "
                                 "to map (open space beyond its range?)")  # fmt: skip
        return ranges, est, None

    def _refresh(self, est: np.ndarray) -> str | None:
        """Every refresh period (or without a goal, or at one): the map so far, its frontiers and the goal; a
        reason to stop when no reachable frontier is left."""
        from hybridnav.navigation.classical import ClassicalNavigator
        from hybridnav.slam.output import live_grid

        cfg, t = self.cfg, self.t
        reached = self.nav is not None and self.nav.mode == "goal_reached"
        if self.track.lost_since is not None:
            return None
        if self.homing and (reached or self.home_failed):
            return ("explored: no reachable frontier is left; "
                    + ("could not get back to the start" if self.home_failed else "back at the start"))  # fmt: skip
        if not self.mapper.keyframes or not (t - self.last_refresh >= cfg.refresh_s or self.goal is None or reached):
            return None
        self.last_refresh = t
        t0 = time.perf_counter()
        grid = live_grid(self.mapper, self.free_pts if self.free_len > 0 else None, self.live_render)
        t1 = time.perf_counter()
        wmap = grid_world_of(grid, f"{self.map_name} (being explored)")
        if self.nav is None:
            rc = self.env.config.robot_config()
            self.nav = ClassicalNavigator(wmap, self.nav_cfg, _SlamPose(), robot=rc)  # type: ignore[arg-type]
        else:
            self.nav.set_map(wmap)
        t2 = time.perf_counter()
        self.rec.timing["render_s"] += t1 - t0
        self.rec.timing["costmap_s"] += t2 - t1
        cost = self.nav._static.cost
        res = grid.resolution
        free, _, unknown = live_classes(grid.probability)
        rcell = (int((est[1] - grid.origin[1]) / res), int((est[0] - grid.origin[0]) / res))
        seed_cell = passable_seed(cost, rcell, int(0.3 / res))
        excluded = excluded_cells(grid, self.blacklist, cfg.blacklist_radius_m)
        self.frontiers = find_frontiers(cost, free, unknown, seed_cell, res, cfg.min_frontier_cells, excluded=excluded)
        still = self.goal is not None and on_frontier(grid, self.frontiers, self.goal, 2 * res)
        if self.goal is not None and reached:
            self.blacklist.append(self.goal)
            still = False
        if self.homing:
            still = True
        if not still:
            self._choose(grid, est)
        if self.goal is None:
            if not self.n_goals:
                return "no reachable frontier from the start: the robot is boxed in (or sees no free space)"
            if not cfg.return_home:
                return "explored: no reachable frontier is left"
            self._go_home(est)
        self.rec.frame(t, grid, (free, unknown), self.start, self.frontiers, self.live, self.goal)
        return None

    def _choose(self, grid: Any, est: np.ndarray) -> None:
        """The nearest frontier not given up on becomes the goal (the same one, moved a little as the map grew,
        keeps its give-up clock); None when there is none."""
        from hybridnav.types import Pose2D

        assert self.nav is not None
        prev, self.goal = self.goal, None
        r = self.cfg.blacklist_radius_m
        for f in self.frontiers:
            g = cell_xy(grid, f.goal)
            if any(math.hypot(g[0] - bx, g[1] - by) < r for bx, by in self.blacklist):
                continue
            self.goal = g
            moved = math.hypot(g[0] - prev[0], g[1] - prev[1]) if prev is not None else math.inf
            if moved < 0.25:
                if moved > 0.5 * grid.resolution:
                    self.nav.retarget(g)
                return
            self.goal_best, self.goal_since = math.inf, self.t
            self.n_goals += 1
            log.debug("t %.1f s: frontier goal (%.2f, %.2f), %.2f m away by the wavefront, from (%.2f, %.2f)",
                      self.t, g[0], g[1], f.distance_m, est[0], est[1])  # fmt: skip
            self.nav.reset(g, None, self.rng, Pose2D(*est))
            return

    def _go_home(self, est: np.ndarray) -> None:
        """No frontier left: the start (the map frame's origin) becomes the goal."""
        from hybridnav.types import Pose2D

        assert self.nav is not None
        self.homing, self.goal = True, (0.0, 0.0)
        self.goal_best, self.goal_since = math.inf, self.t
        self.events.append({"t": round(self.t, 2), "event": "explored; driving back to the start"})
        self.nav.reset(self.goal, None, self.rng, Pose2D(*est))

    def _watch_goal(self, est: np.ndarray) -> None:
        """Give up on a goal the robot has not come 0.1 m closer to for ``goal_timeout_s``."""
        if self.goal is None or self.nav is None:
            return
        d = math.hypot(self.goal[0] - est[0], self.goal[1] - est[1])
        if d < self.goal_best - 0.1:
            self.goal_best, self.goal_since = d, self.t
        elif self.homing and self.t - self.goal_since > self.cfg.goal_timeout_s:
            self.home_failed = True
        elif self.t - self.goal_since > self.cfg.goal_timeout_s:
            log.debug("t %.1f s: gave up on (%.2f, %.2f), %.2f m away, mode %s", self.t, *self.goal, d, self.nav.mode)
            self.blacklist.append(self.goal)
            self.n_given_up += 1
            self.goal = None
            self.last_refresh = -math.inf

    def finish(self, reason: str, progress: Progress | None) -> ExploreResult:
        """The map of what was mapped (optimized, every scan matched to it) and the record scored against the
        world: :func:`~hybridnav.explore.record.finish_exploration`."""
        from hybridnav.explore.record import finish_exploration

        return finish_exploration(self, reason, progress)

    def _drive(self, ranges: np.ndarray, est: np.ndarray) -> str | None:
        """The navigator's command (a turn on the spot before there is a goal) for one period; a collision
        ends the run."""
        from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist

        sim, lc = self.sim, self.lc
        if self.track.lost_since is not None:
            tw = Twist(0.0, 0.5)  # lost: stop and turn on the spot while the map is searched for the robot
        elif self.nav is None or self.goal is None:
            tw = Twist(0.0, 0.8)  # no map yet: turn in place to see around
        else:
            scan = LaserScan(ranges.copy(), self.angles, lc.min_range_m, lc.max_range_m, *self.mount)
            tw = self.nav.act(NavObservation(scan=scan, pose=Pose2D(*est), velocity=self.vel, time_s=self.t))
        if self.cfg.kidnap_at_s is not None and not self.kidnapped and self.t >= self.cfg.kidnap_at_s:
            self.kidnapped = True
            kidnap(sim, self.rng)
        dt = self.env.config.dt_s
        sim.step(np.asarray([self.env.config.robot.to_action(tw)]))
        self.t += dt
        self.vel = Twist(float(sim.vels[0, 0]), float(sim.vels[0, 1]))
        self.travelled += abs(self.vel.v) * dt
        self.reversed_m += max(0.0, -self.vel.v) * dt
        if sim.collision[0]:
            return f"collision at t = {self.t:.1f} s (true pose {np.round(sim.poses[0], 2).tolist()})"
        return None
