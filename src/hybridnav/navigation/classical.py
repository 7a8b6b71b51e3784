"""The classical navigator (the paper's "Navigation"): costmap + A* + DWA + recoveries + a pose source.

Roles as in ROS move_base / Nav2: global planner (A*), controller (DWA), goal checker, progress checker, and
recoveries in order (clear the obstacle layer, rotate in place, back up). The pose it plans from comes from its
:class:`~hybridnav.planning.localization.PoseSource` (noisy by default in evaluation).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.planning.astar import AStarPlanner, path_ahead_blocked
from hybridnav.planning.costmap import INSCRIBED, Costmap, CostmapConfig, PlanningError
from hybridnav.planning.dwa import DWAConfig, DWAPlanner
from hybridnav.planning.localization import GroundTruthPose, PoseSource
from hybridnav.planning.outline import can_turn, outline_free, rear_half
from hybridnav.planning.tracker import ObstacleTracker, TrackerConfig
from hybridnav.robot import TURTLEBOT3_BURGER, BodyConfig, RobotConfig
from hybridnav.types import NavObservation, Pose2D, Twist
from hybridnav.world.maps import WorldMap

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClassicalConfig:
    """Parameters of the classical navigator around its planners."""

    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    dwa: DWAConfig = field(default_factory=DWAConfig)
    cost_multiplier: float = 2.0
    #: added to the robot radius for the inscribed zone (m)
    footprint_padding_m: float = 0.02
    #: plan to the nearest reachable cell within this distance of a blocked goal (m)
    goal_tolerance_m: float = 0.4
    #: the goal checker: stop within this distance of the goal (m) by the estimated pose
    xy_goal_tolerance_m: float = 0.15
    #: replan at this period (s), and whenever the path ahead is blocked
    replan_period_s: float = 1.0
    #: how far ahead along the path a blocked cell triggers a replan (m)
    blocked_lookahead_m: float = 1.5
    #: the progress checker: recover when the robot moved less than this (m) in this time (s)
    progress_distance_m: float = 0.1
    progress_time_s: float = 5.0
    #: LiDAR hits within this distance of the goal are the target being driven to, not obstacles (m), for a round
    #: robot; a polygon's adds how much farther its corners reach than its inscribed circle (the Limo: 0.386 m),
    #: or marks of the target would keep its longer body from bringing the centre within the reach radius
    #: (docs/robots.md)
    goal_ignore_radius_m: float = 0.3
    #: track moving obstacles from the scans and predict them in the DWA (off: ROS's static-world DWA)
    track_moving: bool = True
    #: the global planner avoids where tracked moving obstacles will be within this horizon (s)
    predict_for_planning_s: float = 2.0
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    #: a recovery (rotate, back up) is abandoned when a tracked moving obstacle would reach the robot within this
    #: horizon (s) and margin (m): recoveries do not look, the DWA does
    threat_horizon_s: float = 2.0
    threat_margin_m: float = 0.1
    rotate_speed_radps: float = 1.5
    #: recoveries that know the body: one that cannot turn where it stands backs up instead, a back-up checks the
    #: padded outline's rear half, and each recovery lifts the DWA's oscillation latches (as a new plan does in ROS's
    #: DWA). Off: the recoveries every published figure of the paper's maps was measured with (which rotate a long
    #: body into what it stands beside)
    body_aware_recoveries: bool = False
    #: the DWA's way out of a padded outline that starts on a wall keeps the body's own outline off it (a long body
    #: does not swing a corner into the wall turning on the spot). Off: the published figures (BARN's among them:
    #: on, all 250 x 1 gives 0 collisions instead of 2, success 0.980 instead of 0.976, score 0.4707 instead of
    #: 0.4733)
    escape_keeps_body_clear: bool = False
    #: the DWA's (min v m/s, max v m/s, max w rad/s) when narrower than the robot's, as move_base's min_vel_x /
    #: max_vel_x / max_vel_theta are (the recoveries keep the robot's own limits); None: the robot's
    planner_limits: tuple[float, float, float] | None = None
    backup_speed_mps: float = -0.1
    backup_time_s: float = 1.0


def _map_resolution(world: WorldMap, cfg: CostmapConfig) -> float:
    only_grid = world.grid is not None and not (world.boxes or world.circles or world.polygons or world.lines)
    return world.grid.resolution if only_grid and world.grid is not None else cfg.resolution_m


def _body_outline(body: BodyConfig, world: WorldMap, cfg: ClassicalConfig) -> tuple[tuple[float, float], ...]:
    """The body's own outline for the DWA's escape check: unpadded but for half a cell's diagonal (a cell's cost
    is measured at its centre)."""
    pts = body.padded_polygon(0.5 * math.sqrt(2) * _map_resolution(world, cfg.costmap))
    return tuple((float(x), float(y)) for x, y in pts)


def path_blocked(path: np.ndarray | None, pose: Pose2D, costmap: Costmap, lookahead_m: float) -> bool:
    """Whether the next ``lookahead_m`` of ``path`` (P, 2, map frame) from its point nearest ``pose`` crosses an
    inscribed or lethal cell of ``costmap`` (a path of fewer than two points counts as blocked)."""
    if path is None or len(path) < 2:
        return True
    return bool(path_ahead_blocked(
        np.ascontiguousarray(path, dtype=np.float64), float(pose.x), float(pose.y), float(lookahead_m), costmap.cost,
        costmap.origin[0], costmap.origin[1], costmap.resolution,
    ))  # fmt: skip


def threatened(dynamic: np.ndarray, pose: Pose2D, horizon_s: float, dt: float, radius_m: float,
               margin_m: float) -> bool:  # fmt: skip
    """Whether a tracked moving obstacle (rows [x, y, vx, vy, r], map frame) is predicted to come within its radius
    + the robot's ``radius_m`` + ``margin_m`` of the robot where it stands, within ``horizon_s`` (every ``dt`` s)."""
    d = dynamic
    if not len(d):
        return False
    t = np.arange(0.0, horizon_s + 1e-9, dt)
    gx = d[None, :, 0] + t[:, None] * d[None, :, 2] - pose.x
    gy = d[None, :, 1] + t[:, None] * d[None, :, 3] - pose.y
    return bool(np.any(np.hypot(gx, gy) < d[None, :, 4] + radius_m + margin_m))


def could_stand(static: Costmap, dynamic: np.ndarray, xy: tuple[float, float], radius_m: float,
                moving_mps: float) -> bool:  # fmt: skip
    """:meth:`ClassicalNavigator.could_stand_at` on the static costmap ``static`` and the tracked obstacles
    ``dynamic`` (rows [x, y, vx, vy, r])."""
    j, i = static.world_to_cell(xy[0], xy[1])
    if not static.in_bounds(j, i):
        return False
    if int(static.cost_at(np.array([xy], dtype=np.float64))[0]) >= INSCRIBED:
        return False
    d = dynamic
    if not len(d):
        return True
    moving = np.hypot(d[:, 2], d[:, 3]) > moving_mps
    near = np.hypot(d[:, 0] - xy[0], d[:, 1] - xy[1]) < d[:, 4] + radius_m
    return not bool(np.any(moving & near))


class ClassicalNavigator:
    """A* + DWA on a costmap of the known map, updated from the scans, with recoveries (see module docstring)."""

    def __init__(
        self,
        world: WorldMap,
        config: ClassicalConfig | None = None,
        pose_source: PoseSource | None = None,
        robot: RobotConfig = TURTLEBOT3_BURGER,
    ) -> None:
        """``robot``: its footprint sizes the costmap's inscribed zone and the DWA's collision checks, its limits
        and control period the DWA's velocity window."""
        cfg = config or ClassicalConfig()
        b = robot.body
        dt_s = robot.dt_s
        min_v_mps, max_v_mps, max_w_radps = cfg.planner_limits or b.limits
        # a polygon footprint: the costmap's inscribed zone is its inscribed circle, the DWA checks the outline
        # (padded alike) where a rollout comes within the circumscribed radius of an obstacle, as Nav2 does
        pad = cfg.footprint_padding_m + 0.5 * math.sqrt(2) * _map_resolution(world, cfg.costmap)
        robot_radius_m = b.inscribed_radius_m
        polygon = b.padded_polygon(pad)
        cfg = replace(
            cfg,
            goal_ignore_radius_m=cfg.goal_ignore_radius_m + b.circumscribed_radius_m - b.inscribed_radius_m,
            # a cell's cost is measured between cell centres: add half a cell diagonal, and a padding for the
            # localization error, so a centre outside the inscribed zone is a robot clear of the solids
            costmap=replace(
                cfg.costmap,
                inscribed_radius_m=robot_radius_m + pad,
                circumscribed_radius_m=b.circumscribed_radius_m + pad if len(polygon) else None,
            ),
            dwa=replace(
                cfg.dwa,
                max_vel_x_mps=max_v_mps,
                min_vel_x_mps=min_v_mps,
                max_vel_theta_radps=max_w_radps,
                sim_period_s=dt_s,
                robot_radius_m=b.circumscribed_radius_m,
                footprint=tuple((float(x), float(y)) for x, y in polygon) if len(polygon) else None,
                body_footprint=_body_outline(b, world, cfg) if cfg.escape_keeps_body_clear and len(polygon) else None,
            ),
        )
        self.config = cfg
        self.world = world
        self.pose_source: PoseSource = pose_source or GroundTruthPose()
        self.dt = dt_s
        self.robot = robot
        self.limits = b.limits
        self._static = Costmap.from_world(world, cfg.costmap)
        self.costmap = self._static.copy()
        self.dynamic = np.zeros((0, 5))
        self.planner = AStarPlanner(cfg.cost_multiplier, goal_tolerance_m=cfg.goal_tolerance_m)
        self.dwa = DWAPlanner(cfg.dwa)
        #: the padded polygon the DWA checks (robot frame, m); empty for a round robot; its rear half, which a
        #: back-up moves into new space
        self._outline = np.asarray(cfg.dwa.footprint or (), dtype=np.float64).reshape(-1, 2)
        self._rear = rear_half(self._outline)
        self.tracker = ObstacleTracker(self._static, cfg.tracker) if cfg.track_moving else None
        self.mode = "idle"
        self.goal: tuple[float, float] = (0.0, 0.0)
        self.path: np.ndarray | None = None
        self.pose_estimate: Pose2D | None = None
        self._t = 0.0
        self._velocity = Twist(0.0, 0.0)
        self._last_plan_t = -1e9
        self._progress_ref: tuple[float, float, float] | None = None
        self._recovery_level = 0
        self._recovery: list[Twist] = []
        self.stats: dict[str, int] = {}
        self._pose_rng = np.random.default_rng(0)
        self._started = False

    @property
    def outline(self) -> np.ndarray:
        """The padded footprint polygon (n, 2, robot frame, m) the DWA checks on the costmap; empty: a round robot."""
        return self._outline

    # ------------------------------------------------------------------------------------------ Navigator API

    def reset(
        self,
        goal: tuple[float, float],
        world: WorldMap | None = None,
        rng: np.random.Generator | None = None,
        start: Pose2D | None = None,
    ) -> None:
        if world is not None and world is not self.world:
            self.world = world
            self._static = Costmap.from_world(world, self.config.costmap)
            if self.tracker is not None:
                self.tracker = ObstacleTracker(self._static, self.config.tracker)
        if self.tracker is not None:
            self.tracker.reset()
        self.goal = (float(goal[0]), float(goal[1]))
        self._check_goal(self.goal)
        self.costmap = self._static.copy()
        self.dwa.reset()
        self.path = None
        self._t = 0.0
        self._last_plan_t = -1e9
        self._progress_ref = None
        self._recovery_level = 0
        self._recovery = []
        self.mode = "navigate"
        self.stats = {"plans": 0, "plan_failures": 0, "recoveries": 0, "dwa_failures": 0}
        # the pose source starts at the first observation unless the start is given; either way it draws from
        # this episode's generator
        self._pose_rng = rng or np.random.default_rng(0)
        self._started = start is not None
        if start is not None:
            self.pose_source.reset(start, self._pose_rng)

    def retarget(self, goal: tuple[float, float]) -> None:
        """Drive to ``goal`` (x, y, map frame, m) from now on, keeping the costmap, the tracker and the pose
        estimate (the hybrid calls this when the camera shows the target elsewhere than the map said). A goal off
        the map or inside a static obstacle is a ``ConfigError``, and the old goal stays."""
        g = (float(goal[0]), float(goal[1]))
        self._check_goal(g)
        self.goal = g
        self.path = None  # plan to it on the next step

    def set_map(self, world: WorldMap) -> None:
        """Plan on ``world`` from now on (a map that grows while the robot drives, as in exploration), keeping the
        goal, the mode, the progress checker and any recovery under way; the obstacle layer starts empty on the
        new grid and the path is planned again on the next step."""
        self.world = world
        self._static = Costmap.from_world(world, self.config.costmap)
        self.costmap = self._static.copy()
        if self.tracker is not None:
            self.tracker = ObstacleTracker(self._static, self.config.tracker)
        self.path = None

    def could_stand_at(self, xy: tuple[float, float], radius_m: float, moving_mps: float = 0.1) -> bool:
        """Whether an object of ``radius_m`` could stand at ``xy`` (map frame, m): on the map, outside the static
        map's inscribed zone, and clear of the obstacles tracked now that move faster than ``moving_mps``. (A
        tracked cluster that stands still may be the object itself: the map does not have it, so the tracker
        follows it like any unexplained return until the goal is moved onto it.)"""
        return could_stand(self._static, self.dynamic, xy, radius_m, moving_mps)

    def act(self, obs: NavObservation) -> Twist:
        return self.decide(self.observe(obs))

    def observe(self, obs: NavObservation) -> Pose2D:
        """The part of a step that carries state into the next ones whoever drives: the pose estimate, the moving
        obstacles' tracker and the costmap, from ``obs``. Returns the pose estimate (map frame)."""
        if not self._started:
            self.pose_source.reset(obs.pose, self._pose_rng)
            self._started = True
        pose = self.pose_source.estimate(obs.pose, obs.velocity, self.dt, obs.scan)
        self.pose_estimate = pose
        self._t = obs.time_s
        self._velocity = obs.velocity
        cfg = self.config
        markable = None
        if self.tracker is not None:
            markable = self.tracker.update(
                pose, obs.velocity, obs.scan, obs.time_s, self.goal, cfg.goal_ignore_radius_m
            )
            self.dynamic = self.tracker.predictions(pose)
        self.costmap.update_from_scan(
            pose, obs.scan, ignore_xy=self.goal, ignore_radius_m=cfg.goal_ignore_radius_m, markable=markable
        )
        return pose

    def stand_by(self) -> None:
        """Another navigator drives this step (the hybrid's policy) and :meth:`decide` is not called: a recovery
        under way is dropped, the progress checker starts again and the path is planned afresh when this navigator
        drives again (from where the robot is then), so time and motion it did not command never count as its
        own."""
        self._recovery = []
        self._progress_ref = None
        self.path = None

    def decide(self, pose: Pose2D) -> Twist:
        """The command for this step, after :meth:`observe` gave ``pose``: the goal check, recoveries, the global
        (re)plan and the DWA."""
        cfg = self.config
        if math.hypot(self.goal[0] - pose.x, self.goal[1] - pose.y) < cfg.xy_goal_tolerance_m:
            self.mode = "goal_reached"
            return Twist(0.0, 0.0)
        if self._recovery and self._threatened(pose):
            self._recovery = []  # a recovery is blind: let the DWA evade the moving obstacle that is coming
            self.stats["recoveries_aborted"] = self.stats.get("recoveries_aborted", 0) + 1
        if self._recovery:
            return self._clamp(self._recovery.pop(0))
        if self._stuck(pose):
            return self._start_recovery(pose, "no progress")
        replan = self.path is None or self._t - self._last_plan_t >= cfg.replan_period_s or self._path_blocked(pose)
        if replan and not self._plan(pose):
            return self._start_recovery(pose, "no global path")
        assert self.path is not None
        res = self.dwa.command(pose, self._velocity, self.path, self.costmap, self.dynamic)
        if res.twist is None:
            self.stats["dwa_failures"] += 1
            # a fresh path may help before recovering
            if self._plan(pose):
                res = self.dwa.command(pose, self._velocity, self.path, self.costmap, self.dynamic)
            if res.twist is None:
                return self._start_recovery(pose, "no valid trajectory")
        self.mode = "navigate"
        return self._clamp(res.twist)

    # ------------------------------------------------------------------------------------------ internals

    def _check_goal(self, goal: tuple[float, float]) -> None:
        """A goal off the map or inside a static obstacle is the caller's mistake: say so instead of wandering."""
        gx, gy = goal
        if not (math.isfinite(gx) and math.isfinite(gy)):
            raise ConfigError(f"goal must be finite (m, map frame), got {goal}")
        j, i = self._static.world_to_cell(gx, gy)
        if not self._static.in_bounds(j, i):
            x0, y0 = self._static.origin
            h, w = self._static.shape
            r = self._static.resolution
            raise ConfigError(
                f"goal {goal} is off the map {self.world.name!r} (x in [{x0:.2f}, {x0 + w * r:.2f}], "
                f"y in [{y0:.2f}, {y0 + h * r:.2f}] m)"
            )
        if self._static.static_lethal[j, i]:
            raise ConfigError(f"goal {goal} lies inside an obstacle of map {self.world.name!r}; pick a free point")

    def _clamp(self, t: Twist) -> Twist:
        return t.clamped(*self.limits)

    def _plan(self, pose: Pose2D) -> bool:
        self._last_plan_t = self._t
        self.stats["plans"] += 1
        cm = self.costmap
        if len(self.dynamic) and self.config.predict_for_planning_s > 0:
            # where the tracked moving obstacles will be over the next seconds: keep the global path off it
            ts = np.arange(0.0, self.config.predict_for_planning_s + 1e-9, 0.25)
            d = self.dynamic
            pts = (d[None, :, :2] + ts[:, None, None] * d[None, :, 2:4]).reshape(-1, 2)
            pts = pts[np.hypot(pts[:, 0] - pose.x, pts[:, 1] - pose.y) > float(d[:, 4].max()) + 0.25]
            cm = self.costmap.with_marks(pts, float(d[:, 4].max()))
        try:
            res = self.planner.plan(cm, (pose.x, pose.y), self.goal)
        except PlanningError as e:
            log.debug("planning failed: %s", e)
            res = None
        if res is None or res.path is None:
            self.stats["plan_failures"] += 1
            return False
        self.path = res.path.points
        return True

    def _path_blocked(self, pose: Pose2D) -> bool:
        return path_blocked(self.path, pose, self.costmap, self.config.blocked_lookahead_m)

    def _threatened(self, pose: Pose2D) -> bool:
        cfg = self.config
        return threatened(self.dynamic, pose, cfg.threat_horizon_s, self.dt, self.robot.radius_m, cfg.threat_margin_m)

    def _stuck(self, pose: Pose2D) -> bool:
        cfg = self.config
        if self._progress_ref is None:
            self._progress_ref = (pose.x, pose.y, self._t)
            return False
        x, y, t = self._progress_ref
        if math.hypot(pose.x - x, pose.y - y) >= cfg.progress_distance_m:
            self._progress_ref = (pose.x, pose.y, self._t)
            self._recovery_level = 0
            return False
        return self._t - t >= cfg.progress_time_s

    def _start_recovery(self, pose: Pose2D, why: str) -> Twist:
        """Recoveries in order: clear the obstacle layer, rotate in place, back up; then start over (with
        ``body_aware_recoveries``, see :class:`ClassicalConfig`)."""
        cfg = self.config
        level = self._recovery_level % 3
        self._recovery_level += 1
        self.stats["recoveries"] += 1
        self._progress_ref = (pose.x, pose.y, self._t)
        self.path = None
        log.debug("recovery %d (%s) at t=%.1f", level, why, self._t)
        if cfg.body_aware_recoveries:
            self.dwa.reset()
            if level == 1 and not can_turn(self.costmap, self._outline, pose):
                level = 2  # a long body that cannot turn where it stands backs up first
        if level == 0:
            self.mode = "recovery:clear_costmap"
            self.costmap.clear_obstacle_layer()
            return Twist(0.0, 0.0)
        if level == 1:
            self.mode = "recovery:rotate"
            n = int(math.ceil(2 * math.pi / (cfg.rotate_speed_radps * self.dt)))
            self._recovery = [Twist(0.0, cfg.rotate_speed_radps)] * n
        else:
            self.mode = "recovery:back_up"
            n = int(math.ceil(cfg.backup_time_s / self.dt))
            back = np.linspace(0.05, abs(cfg.backup_speed_mps) * cfg.backup_time_s + 0.1, 6)
            behind = np.stack([pose.x - back * math.cos(pose.theta), pose.y - back * math.sin(pose.theta)], axis=1)
            free = bool(np.all(self.costmap.cost_at(behind) < INSCRIBED))
            if cfg.body_aware_recoveries:
                free = free and all(outline_free(self.costmap, self._rear, x, y, pose.theta) for x, y in behind)
            self._recovery = [Twist(cfg.backup_speed_mps if free else 0.0, 0.0)] * n
        return self._clamp(self._recovery.pop(0))
