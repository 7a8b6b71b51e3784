"""The navigator node's logic without a middleware (:class:`NavigatorCore`): feed it the messages' contents, ask it
for a command each control tick; the watchdog, the scan checks, the goal and map handling and the builtin
localization live here, tested without ROS."""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hybridnav.geometry import compose, inverse
from hybridnav.node import convert
from hybridnav.node.checks import InputChecks
from hybridnav.node.params import NodeParams
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist
from hybridnav.world.maps import WorldMap

#: how many latency samples the node keeps for its figures (a day at 10 Hz is 864,000)
LATENCY_KEEP = 100_000


class TickFigures:
    """The node's timing, bounded for a node that runs all day: scan arrival -> command publication and the
    navigator's step time (s), the newest :data:`LATENCY_KEEP` of each, and the same since the last report."""

    def __init__(self) -> None:
        self.latencies_s: deque[float] = deque(maxlen=LATENCY_KEEP)
        self.step_s: deque[float] = deque(maxlen=LATENCY_KEEP)
        self._window: deque[float] = deque(maxlen=LATENCY_KEEP)
        self._window_steps: deque[float] = deque(maxlen=LATENCY_KEEP)
        self._window_ages: deque[float] = deque(maxlen=LATENCY_KEEP)
        self.ticks = 0
        self.worst_latency_s = 0.0

    def step(self, took_s: float) -> None:
        self.step_s.append(took_s)
        self._window_steps.append(took_s)
        self.ticks += 1

    def age(self, age_s: float) -> None:
        """A scan's age on arrival: the node clock then minus its stamp (transport and any queue before the node)."""
        self._window_ages.append(age_s)

    def latency(self, lag_s: float) -> None:
        self.latencies_s.append(lag_s)
        self._window.append(lag_s)
        self.worst_latency_s = max(self.worst_latency_s, lag_s)

    def report(self, mode: str) -> dict[str, Any]:
        """The figures since the last report: every scan -> command latency (ms, rounded to 1 us), its median, p99
        and max, the step's median and max (ms); the scans' median and largest age on arrival (ms); the ticks and
        the worst latency over the node's life; ``mode``."""
        lat, steps, ages = sorted(self._window), sorted(self._window_steps), sorted(self._window_ages)
        raw = [round(1e3 * v, 3) for v in self._window]
        self._window.clear()
        self._window_steps.clear()
        self._window_ages.clear()

        def q(t: list[float], f: float) -> float:
            return 1e3 * t[min(len(t) - 1, int(f * len(t)))] if t else 0.0

        return {
            "latency_ms": raw, "latency_median_ms": q(lat, 0.5), "latency_p99_ms": q(lat, 0.99),
            "latency_max_ms": 1e3 * lat[-1] if lat else 0.0, "step_median_ms": q(steps, 0.5),
            "step_max_ms": 1e3 * steps[-1] if steps else 0.0, "ticks": self.ticks,
            "worst_latency_ms": 1e3 * self.worst_latency_s, "mode": mode,
            "scan_age_median_ms": q(ages, 0.5), "scan_age_max_ms": 1e3 * ages[-1] if ages else 0.0,
        }  # fmt: skip

    def summary(self, rate_hz: float) -> dict[str, float]:
        """Median, p95 and max (ms) of the kept latencies and of the step times."""
        from hybridnav.bench import timing_ms

        if not self.latencies_s:
            return {"samples": 0}
        steps = timing_ms(self.step_s)
        return {
            "samples": len(self.latencies_s),
            **timing_ms(self.latencies_s),
            "step_median_ms": steps["median_ms"],
            "step_p95_ms": steps["p95_ms"],
            "rate_hz": rate_hz,
        }


@dataclass
class _Stamped:
    value: Any
    t: float  # arrival time (s, the node's clock)
    wall: float = 0.0  # arrival time (s, time.perf_counter), for latency figures


@dataclass
class NavigatorCore:
    """The node's logic without rospy: feed it messages' contents, ask it for a command each control tick."""

    params: NodeParams = field(default_factory=NodeParams)

    def __post_init__(self) -> None:
        from hybridnav.navigation.factory import build_navigator, options_for, robot_option
        from hybridnav.robot import RobotConfig, robot_profile
        from hybridnav.world.registry import load_map

        p = self.params
        # the robot: its profile, else the TurtleBot3 Burger with what ~policy_map's world says of it
        policy_world = load_map(p.policy_map)
        self.robot = robot_profile(p.robot) if p.robot else RobotConfig.from_env_defaults(policy_world.env_defaults)
        options = options_for(
            p.method,
            {"detector": p.detector, "policy": p.policy or None, "pose": "ground_truth"}
            | robot_option(p.method, p.any_robot),
        )
        # the map the navigator is built on is replaced by /map (or ~world) at every reset
        self.nav = build_navigator(p.method, policy_world, self.robot, options, map_name=p.policy_map)
        self.limits = self.robot.limits
        self.world: WorldMap | None = None
        if p.world:
            self.world = load_map(p.world)
        self.goal: tuple[float, float] | None = None
        #: why the current goal cannot be reached (off the map, no free point near it), else None
        self.goal_error: str | None = None
        self.scan: _Stamped | None = None
        #: why the newest scan was rejected (the node commands zero until a good scan arrives), else None
        self.bad_scan: str | None = None
        self.odom: _Stamped | None = None
        self.image: _Stamped | None = None
        self.map_to_odom = Pose2D(0.0, 0.0, 0.0)
        self.mode = "idle"
        self._ready = False
        self._rng = np.random.default_rng(p.seed)
        #: scan -> command latency and the navigator's step time
        self.figures = TickFigures()
        self._used: _Stamped | None = None
        self._counted: _Stamped | None = None
        self._active = False
        if p.localization not in ("external", "builtin"):
            raise ValueError(f"~localization must be 'external' or 'builtin', got {p.localization!r}")
        self.localizer: Any = None
        self._localized_world: WorldMap | None = None
        self._localized_scan: _Stamped | None = None
        self.initial_pose = Pose2D(p.initial_x, p.initial_y, p.initial_yaw)
        #: the initial pose's spread as given on /initialpose (m per axis, rad); None: AMCL's defaults
        self.initial_spread: tuple[float, float] | None = None
        #: (the node clock's last value, the wall time it took it), for :meth:`wall_stale`
        self._clock: tuple[float, float] | None = None
        #: the inputs' order and continuity (:mod:`hybridnav.node.checks`)
        self.checks = InputChecks(float(self.limits[1]), float(self.limits[2]))
        #: why the odometry cannot be followed now (it jumped; the robot stops until it follows on), else None
        self.bad_odom: str | None = None
        #: (key, sentence) the node should log, newest last (the node drains it)
        self.notices: deque[tuple[str, str]] = deque(maxlen=100)

    # ---- inputs
    def on_scan(self, scan: LaserScan, t: float, wall: float = 0.0, stamp: float | None = None) -> None:
        """A new scan, arrived at ``t`` (node clock, s) / ``wall`` (``time.perf_counter``, s), stamped ``stamp``
        (its header's, s; None: unstamped). An implausible one (too many ranges, too narrow a field of view, out
        of order) raises :class:`~hybridnav.node.convert.MessageError` and stops the robot until a good one comes."""
        p = self.params
        order, new_line = self.checks.scan(stamp)
        if order is not None and not new_line:
            self.reject_scan(order)
            raise convert.MessageError(order)
        if new_line and order is not None:
            self.notices.append(("scan-time", order))
        rate = self.checks.scan_rate(wall) if wall else None
        if rate is not None:
            self.notices.append(("scan-rate", rate))
        n = int(np.asarray(scan.ranges).size)
        fov = float(np.degrees(abs(scan.angles[-1] - scan.angles[0]) * n / max(n - 1, 1))) if n > 1 else 0.0
        need = p.min_scan_fov_deg or 0.9 * self.robot.lidar.fov_deg
        why = None
        if n > p.max_scan_ranges:
            why = f"LaserScan has {n} ranges, more than ~max_scan_ranges {p.max_scan_ranges}; the robot stops"
        elif fov < need:
            why = f"LaserScan covers {fov:.1f} deg, less than the {need:.0f} deg the navigator needs; the robot stops"
        if why is not None:
            self.reject_scan(why)
            raise convert.MessageError(why)
        lc = self.robot.lidar
        if (lc.mount_x_m or lc.mount_y_m) and not (scan.origin_x_m or scan.origin_y_m):
            scan = replace(scan, origin_x_m=lc.mount_x_m, origin_y_m=lc.mount_y_m)
        self.scan = _Stamped(scan, t, wall)
        self.bad_scan = None
        if stamp is not None and not new_line:
            self.figures.age(t - stamp)

    def reject_scan(self, reason: str) -> None:
        """The newest scan could not be trusted (inconsistent, all invalid): command zero until a good one comes."""
        self.bad_scan = reason

    def on_odom(self, pose: Pose2D, velocity: Twist, t: float, wall: float = 0.0, stamp: float | None = None) -> None:
        """A new odometry pose and velocity, arrived at ``t`` (node clock, s) / ``wall`` (``time.perf_counter``),
        stamped ``stamp`` (s; None: unstamped). One out of order raises :class:`~hybridnav.node.convert.MessageError`
        (dropped); a jump is taken, said, and stops the robot until the next one follows on (the builtin
        localization starts again from its estimate, so the jump is not taken for motion)."""
        dropped, said, jumped = self.checks.odom(pose, stamp, t)
        if dropped is not None:
            raise convert.MessageError(dropped)
        if said is not None:
            self.notices.append(("odom-jump" if jumped else "odom-time", said))
        if jumped and self.localizer is not None and self.odom is not None:
            est = self.pose()
            if est is not None:
                self.initial_pose, self.localizer = est, None  # restarted at the next step, at the estimate
        self.bad_odom = said if jumped else None
        self.odom = _Stamped((pose, velocity), t, wall)

    def wall_stale(self, now: float, wall: float) -> str | None:
        """Why the robot must stop by the wall clock (``time.perf_counter``, s), whatever the node's clock says, or
        None: the scan or the odometry has not arrived for ``~timeout_s`` of wall time, or the node's clock (a
        simulator's /clock with use_sim_time) has not advanced for that long. Call it at least once per tick."""
        if self._clock is None or now != self._clock[0]:
            self._clock = (now, wall)
        limit = self.params.timeout_s
        if self.scan is not None and self.scan.wall and wall - self.scan.wall > limit:
            return "scan stopped (wall clock)"
        if self.odom is not None and self.odom.wall and wall - self.odom.wall > limit:
            return "odometry stopped (wall clock)"
        if self.scan is not None and wall - self._clock[1] > limit:
            return "clock stopped"
        return None

    def on_map_to_odom(self, tf: Pose2D) -> None:
        if self.params.localization == "external":
            self.map_to_odom = tf

    def on_initial_pose(self, pose: Pose2D, spread: tuple[float, float] | None = None) -> None:
        """A new initial pose (map frame): builtin localization starts again around it, its particles spread by
        ``spread`` (m per axis, rad; None: AMCL's defaults), as AMCL reads the covariance of /initialpose."""
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
            raise convert.MessageError(f"initial pose {pose} is not finite")
        self.initial_pose = pose
        self.initial_spread = spread
        self.localizer = None

    def localize(self) -> None:
        """Builtin localization: feed the newest scan (once) and odometry to AMCL and keep its map -> odom."""
        if self.params.localization != "builtin" or self.world is None or self.odom is None or self.scan is None:
            return
        from hybridnav.planning.amcl import AmclConfig, AmclPose

        odom_pose, velocity = self.odom.value
        if self.localizer is None or self._localized_world is not self.world:
            config = AmclConfig(odom_slip=0.0, odom_scale_sigma=0.0)
            if self.initial_spread is not None:
                sxy, sth = self.initial_spread
                config = replace(config, initial_sigma_xy_m=sxy, initial_sigma_theta_rad=sth)
            self.localizer = AmclPose(self.world, config)
            self.localizer.start(self.initial_pose, odom_pose, self._rng)
            self._localized_world = self.world
        if self.scan is self._localized_scan:
            return
        self._localized_scan = self.scan
        est = self.localizer.estimate(odom_pose, velocity, 1.0 / self.params.rate_hz, self.scan.value)
        m = compose(est.as_array(), inverse(odom_pose.as_array()))
        self.map_to_odom = Pose2D(float(m[0]), float(m[1]), float(m[2]))

    def on_image(self, frame: np.ndarray, t: float) -> None:
        self.image = _Stamped(frame, t)

    def on_map(self, world: WorldMap) -> None:
        if self.params.mapless:
            return  # mapless: the map is the blank one around the robot and the goal
        self.world = world
        self._ready = False

    def on_goal(self, x: float, y: float) -> None:
        if not (math.isfinite(x) and math.isfinite(y)):
            raise convert.MessageError(f"goal ({x}, {y}) is not finite")
        if self.goal is not None and math.hypot(x - self.goal[0], y - self.goal[1]) < 1e-3:
            return  # the same goal again (a latched goal re-delivered, a publisher that repeats it): carry on
        self.goal = (x, y)
        self.goal_error = None
        self._ready = False
        # not "reached" any more: the last goal's mode must not answer for this one before the next step
        self.mode = "goal received"
        if self.params.mapless:
            self.world = None  # a blank map around the robot and this goal, made at the next tick

    def clear_goal(self) -> None:
        """Forget the goal: the robot stops (mode "idle: no goal") until the next one."""
        self.goal = None
        self.goal_error = None
        self._ready = False

    # ---- output
    def pose(self) -> Pose2D | None:
        """The robot's pose in the map frame: ``map -> odom`` composed with the odometry pose."""
        if self.odom is None:
            return None
        o: Pose2D = self.odom.value[0]
        return Pose2D.from_array(compose(self.map_to_odom.as_array(), o.as_array()))

    def step(self, now: float, wall: float | None = None) -> Twist:
        """The command for this tick (zero unless every input is fresh and a goal is set); ``mode`` says why.
        ``now``: the node's clock (s); ``wall``: ``time.perf_counter()`` (s), for the wall-clock watchdog."""
        t0 = time.perf_counter()
        back = self.checks.clock(now)
        if back is not None:  # what arrived on the old time line is not fresh on the new one
            self.notices.append(("clock", back + ": waiting for fresh scans and odometry"))
            self.scan = self.odom = self.image = None
        self._used = self.scan  # the scan this command is computed from (another may arrive meanwhile)
        stale = self.wall_stale(now, wall) if wall is not None else None
        if stale is not None:
            self.mode = f"watchdog: {stale}"
            cmd = Twist(0.0, 0.0)
        else:
            cmd = self._step(now)
        self._active = not self.mode.startswith(("idle", "watchdog", "reached"))
        if self._active:  # the navigator ran: its compute time
            self.figures.step(time.perf_counter() - t0)
        return cmd.clamped(*self.limits) if math.isfinite(cmd.v) and math.isfinite(cmd.w) else Twist(0.0, 0.0)

    def _step(self, now: float) -> Twist:
        p = self.params
        self.localize()
        if self.goal is None:
            self.mode = "idle: no goal"
            return Twist(0.0, 0.0)
        if self.world is None and p.mapless:
            self.world = blank_map(self.pose(), self.goal)
        if self.world is None:
            self.mode = "idle: no map" if not p.mapless else "idle: mapless, waiting for odometry"
            return Twist(0.0, 0.0)
        if not self._ready:  # before the sensors' checks: a goal off the map is said at once, sensors or not
            if not aim(self, self.goal, self.world):
                return Twist(0.0, 0.0)
            self._ready = True
        if self.bad_scan is not None:
            self.mode = f"stopped: bad scan ({self.bad_scan})"
            return Twist(0.0, 0.0)
        if self.bad_odom is not None:
            self.mode = "stopped: odometry jumped"
            return Twist(0.0, 0.0)
        if self.scan is None or now - self.scan.t > p.timeout_s:
            self.mode = "watchdog: scan stale"
            return Twist(0.0, 0.0)
        if self.odom is None or now - self.odom.t > p.timeout_s:
            self.mode = "watchdog: pose stale"
            return Twist(0.0, 0.0)
        pose = self.pose()
        assert pose is not None
        if math.hypot(self.goal[0] - pose.x, self.goal[1] - pose.y) < p.reach_m:
            self.mode = "reached"
            return Twist(0.0, 0.0)
        frame = self.image.value if self.image is not None and now - self.image.t <= p.timeout_s else None
        obs = NavObservation(
            scan=self.scan.value, pose=pose, velocity=self.odom.value[1], frame=frame, time_s=float(now)
        )
        cmd = self.nav.act(obs)
        self.mode = self.nav.mode
        return cmd

    def warm_up(self) -> float:
        """:func:`warm_up` of this node's navigator (seconds taken)."""
        return warm_up(self)

    def global_path(self) -> np.ndarray | None:
        """The map-based half's current path (P, 2) in the map frame, if it has one (none without a goal: not the
        warm-up's, nor a finished goal's)."""
        if self.goal is None or not self._ready:
            return None
        nav = getattr(self.nav, "classical", self.nav)
        path = getattr(nav, "path", None)
        return None if path is None else np.asarray(path)

    def note_published(self, now_wall: float) -> None:
        """Record the latency from a scan's arrival to the publication of the first navigator command computed
        from it (call right after publishing the command of :meth:`step`), when that command drove (not idle, not
        stopped). A later command from the same scan is not its latency: a goal that came after the scan's own
        command makes the next tick's command the first to drive, a period later, from a scan already answered."""
        if self._used is not None and self._used is not self._counted:
            if self._active:
                self.figures.latency(now_wall - self._used.wall)
            self._counted = self._used

    def latency_summary(self) -> dict[str, float]:
        """Scan arrival -> /cmd_vel publication (ms), and the navigator's own compute time per tick (ms)."""
        return self.figures.summary(self.params.rate_hz)


def aim(core: NavigatorCore, goal: tuple[float, float], world: WorldMap) -> bool:
    """Reset ``core``'s navigator towards ``goal`` on ``world``; a goal on an obstacle of the map (the target object
    as a SLAM map holds it) moves to the nearest free point within 0.5 m; a goal off the map, or with no free
    point near it, stops the robot (the core's mode says why)."""
    from hybridnav.config import ConfigError
    from hybridnav.planning.costmap import free_goal_near

    try:
        core.nav.reset(goal, world, core._rng)
        return True
    except ConfigError as e:
        near = free_goal_near(world, goal)
        if near is None:
            core.mode = f"stopped: {e}"
            core.goal_error = str(e)
            return False
    core.nav.reset(near, world, core._rng)
    core.mode = f"goal moved to the free point ({near[0]:.2f}, {near[1]:.2f}) next to it"
    return True


def warm_up(core: NavigatorCore, steps: int = 3) -> float:
    """Drive the navigator a few steps on its policy map, between two free points, with a plausible scan and
    a grey camera frame, so that its compiled kernels and the detector load here and not in the first goal's
    command; the next goal resets it. Returns the seconds it took (a failure is only logged)."""
    import logging

    from hybridnav.planning.costmap import free_goal_near
    from hybridnav.world.registry import load_map

    t0 = time.perf_counter()
    try:
        world = load_map(core.params.policy_map)
        (x0, y0, x1, y1), mid = world.bounds, (0.0, 0.0)
        start = free_goal_near(world, (x0 + 0.25 * (x1 - x0), y0 + 0.25 * (y1 - y0)), 2.0) or mid
        goal = free_goal_near(world, (x0 + 0.75 * (x1 - x0), y0 + 0.75 * (y1 - y0)), 2.0) or mid
        core.nav.reset(goal, world, np.random.default_rng(0))
        k = 360
        scan = LaserScan(np.full(k, np.inf), np.linspace(-math.pi, math.pi, k, endpoint=False), 0.12, 3.5)
        cam = getattr(core.robot, "camera", None)
        frame = np.full((cam.height, cam.width, 3), 128, np.uint8) if cam is not None else None
        for i in range(steps):
            core.nav.act(NavObservation(scan=scan, pose=Pose2D(*start, 0.0), frame=frame, time_s=0.1 * i))
        if core.params.localization == "builtin":  # the particle filter's kernels too
            from hybridnav.planning.amcl import AmclPose

            amcl = AmclPose(world)
            amcl.start(Pose2D(*start, 0.0), Pose2D(*start, 0.0), np.random.default_rng(0))
            walls = replace(scan, ranges=np.full(k, 2.0))
            for _ in range(steps):
                amcl.estimate(Pose2D(*start, 0.0), Twist(0.0, 0.0), 0.1, walls)
    except Exception as e:  # optional: the first goal pays the loading instead
        logging.getLogger(__name__).warning("hybridnav: the navigator's warm-up failed (%s)", e)
    return time.perf_counter() - t0


def blank_map(pose: Pose2D | None, goal: tuple[float, float]) -> WorldMap | None:
    """Mapless: a blank map of the odom frame around the robot's odometry ``pose`` and ``goal`` (None before the
    first odometry)."""
    from hybridnav.navigation.mapless import blank_world, mapless_window

    if pose is None:
        return None
    return blank_world(mapless_window((pose.x, pose.y), goal), name="mapless")
