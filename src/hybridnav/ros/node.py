"""``hybridnav ros navigate``: any hybridnav navigator (default: the paper's hybrid) as a ROS 1 node.

Subscribes (names are ROS parameters, defaults for a TurtleBot3 / Limo):

- ``~scan_topic`` (``/scan``, sensor_msgs/LaserScan): resampled by angle to the policy's beams
- ``~odom_topic`` (``/odom``, nav_msgs/Odometry): pose and velocity; a ``map -> odom`` transform on ``/tf``
  (AMCL, a SLAM node) is composed with it when present
- ``~image_topic`` (``/camera/image_raw``, sensor_msgs/Image, rgb8 / bgr8 / rgba8 / bgra8 / mono8)
- ``~map_topic`` (``/map``, nav_msgs/OccupancyGrid): what the map-based half plans on (or ``~world``: a
  built-in map or a world file, when there is no map server)
- ``~goal_topic`` (``/move_base_simple/goal``, geometry_msgs/PoseStamped, map frame): where the target is

Publishes ``~cmd_topic`` (``/cmd_vel``, geometry_msgs/Twist) at ``~rate_hz`` (10), the mode (``~mode``,
std_msgs/String) and the global path (``~path``, nav_msgs/Path). Other parameters: ``~method`` (hybrid,
navigation, sac, sac_bc, bc), ``~policy`` (a policy file or a map name for a shipped policy; default
``~policy_map``'s), ``~policy_map`` (map2; its world's ``env_defaults`` may also describe the robot: limits,
LiDAR, camera; TurtleBot3 Burger otherwise),
``~detector`` (threshold, onnx, onnx:PATH), ``~timeout_s`` (0.5), ``~stats_file``, ``~publish_on_scan`` (also
publish as soon as each scan arrives, for the lowest latency).

Localization: ``~localization`` = ``external`` (default: ``map -> odom`` from /tf) or ``builtin`` (hybridnav's AMCL
on /scan, /odom and the map, Nav2 AMCL's model and defaults; it starts around ``~initial_x``, ``~initial_y``,
``~initial_yaw`` or the pose on ``/initialpose`` and broadcasts ``map -> odom`` on /tf each tick), for a robot that
has no localization of its own.

Safety: zero velocity whenever the scan or the pose is older than ``~timeout_s`` (the watchdog, on the node's
clock and on the wall clock: with use_sim_time a simulator that dies stops /clock, and with it rospy's timers, so
a wall-clock thread then publishes the zeros, also when the clock alone stops), before a goal and a map arrive,
once the goal is reached, and from a scan that cannot be trusted (range count inconsistent with its angles, no
valid range, more than ``~max_scan_ranges``, a field of view under ``~min_scan_fov_deg``) until a good one comes;
every command is clamped to the robot's limits; shutdown publishes a zero Twist; a malformed message is logged
(throttled, per type) and dropped.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, Protocol

import numpy as np

from hybridnav.geometry import compose, inverse
from hybridnav.ros import convert
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist
from hybridnav.world.maps import WorldMap


@dataclass(frozen=True)
class NodeParams:
    """The navigator node's parameters (``_name:=`` on ROS 1, ``-p name:=`` on ROS 2), read and checked once when
    the node starts."""

    method: str = "hybrid"
    policy_map: str = "map2"
    policy: str = ""
    detector: str = "threshold"
    world: str = ""
    rate_hz: float = 10.0
    timeout_s: float = 0.5
    #: the node stops (zero command, mode "reached") within this distance of the goal by its own pose estimate (m);
    #: below the simulator's 0.3 m success radius, so a few cm of localization error do not stop it just outside
    reach_m: float = 0.2
    scan_topic: str = "/scan"
    odom_topic: str = "/odom"
    image_topic: str = "/camera/image_raw"
    map_topic: str = "/map"
    goal_topic: str = "/move_base_simple/goal"
    cmd_topic: str = "/cmd_vel"
    mode_topic: str = "~mode"
    path_topic: str = "~path"
    map_frame: str = "map"
    stats_file: str = ""
    seed: int = 0
    #: also compute and publish a command as soon as each scan arrives (the timer then only fills gaps, e.g.
    #: the watchdog's zeros when the scan stops): latency = compute time instead of up to one timer period
    publish_on_scan: bool = False
    #: "external": the map -> odom transform comes from /tf (AMCL, a SLAM node); "builtin": this node localizes
    #: with hybridnav's AMCL on /scan, /odom and the map, and broadcasts map -> odom itself
    localization: str = "external"
    #: builtin localization: the initial pose in the map frame (m, rad), until one arrives on /initialpose
    initial_x: float = 0.0
    initial_y: float = 0.0
    initial_yaw: float = 0.0
    #: a scan must cover at least this field of view (deg); 0: 90 % of the robot's LiDAR (360 deg for the
    #: TurtleBot3): a scan of a few degrees cannot show the obstacles the navigator steers around
    min_scan_fov_deg: float = 0.0
    #: a scan with more ranges than this is implausible for a 2-D LiDAR and stops the robot
    max_scan_ranges: int = 20_000
    #: the robot: a profile name (turtlebot3_burger, limo) or a profile YAML file; "": the TurtleBot3 Burger with
    #: what ~policy_map's world says of it. Its LiDAR mount places the scans (the LaserScan's frame is taken to be
    #: the profile's LiDAR), its footprint is what the planners keep clear
    robot: str = ""
    #: drive a policy trained for another robot profile
    any_robot: bool = False

    @classmethod
    def from_ros(cls, rospy: Any) -> NodeParams:
        """The node's private parameters (``~name``), each checked against its default's type."""
        from hybridnav.config import check_value

        kw = {}
        for f in fields(cls):
            default: Any = f.default  # every field has a plain default
            kw[f.name] = check_value(type(default), rospy.get_param("~" + f.name, default), f"parameter ~{f.name}")
        return cls(**kw)

    #: the parameters that must be > 0 (a subclass adds its own)
    POSITIVE: ClassVar[tuple[str, ...]] = ("rate_hz", "timeout_s", "reach_m")

    def __post_init__(self) -> None:
        from hybridnav.config import ConfigError

        for name in self.POSITIVE:
            if not getattr(self, name) > 0:
                raise ConfigError(f"parameter ~{name} must be positive, got {getattr(self, name)}")
        if self.max_scan_ranges < 1 or not 0 <= self.min_scan_fov_deg <= 360:
            raise ConfigError("parameters: ~max_scan_ranges must be >= 1 and ~min_scan_fov_deg in [0, 360]")


#: ``hybridnav ros navigate --help``: each parameter (``_name:=value`` on the command line), with its unit
PARAM_HELP: dict[str, str] = {
    "method": "navigator: hybrid, navigation, learned, sac, sac_bc, bc, dagger, ...",
    "policy_map": "map whose shipped policy and robot description (env_defaults) are used",
    "policy": "a policy .npz, or a map name for its shipped policy (default: policy_map's)",
    "detector": "target detector: threshold, onnx (shipped YOLO-v7-tiny), onnx:PATH",
    "world": "built-in map or world file to plan on when there is no /map (default: /map)",
    "rate_hz": "control rate (Hz)",
    "timeout_s": "watchdog: zero /cmd_vel when the scan or pose is older than this (s, node and wall clock)",
    "reach_m": "stop within this distance of the goal by the pose estimate (m)",
    "scan_topic": "sensor_msgs/LaserScan in",
    "odom_topic": "nav_msgs/Odometry in",
    "image_topic": "sensor_msgs/Image in (rgb8, bgr8, rgba8, bgra8, mono8)",
    "map_topic": "nav_msgs/OccupancyGrid in",
    "goal_topic": "geometry_msgs/PoseStamped in (map frame): the target",
    "cmd_topic": "geometry_msgs/Twist out",
    "mode_topic": "std_msgs/String out: what the navigator is doing",
    "path_topic": "nav_msgs/Path out: the global path",
    "map_frame": "frame of /map and the goal",
    "stats_file": "write the scan-to-command latency figures (JSON) here on shutdown",
    "seed": "seed of the navigator's randomness (localization particles)",
    "publish_on_scan": "also publish a command as soon as each scan arrives (lowest latency)",
    "localization": "external (map -> odom from /tf) or builtin (hybridnav's AMCL)",
    "initial_x": "builtin localization: initial x in the map frame (m)",
    "initial_y": "builtin localization: initial y in the map frame (m)",
    "initial_yaw": "builtin localization: initial heading in the map frame (rad)",
    "min_scan_fov_deg": "a scan must cover this field of view (deg; 0: 90 % of the robot's LiDAR)",
    "max_scan_ranges": "a scan with more ranges stops the robot",
    "robot": "robot profile: turtlebot3_burger, limo, or a profile YAML file (default: the Burger)",
    "any_robot": "drive a policy trained for another robot profile",
    # ROS 2 only (hybridnav.ros2.nav2.Nav2Params)
    "goal_pose_topic": 'geometry_msgs/PoseStamped in, as RViz2\'s 2D Goal Pose publishes it ("": off)',
    "action_name": 'the nav2_msgs/action/NavigateToPose server ("": off)',
    "plan_topic": "nav_msgs/Path out: the A* path (as Nav2's /plan)",
    "costmap_topic": "nav_msgs/OccupancyGrid out: the costmap, Nav2's 0..100 scale",
    "feedback_hz": "NavigateToPose feedback rate (Hz)",
    "costmap_hz": "costmap publication rate (Hz)",
}


def param_help(cls: type | None = None) -> str:
    """The node's parameters (of ``cls``, :class:`NodeParams` by default) with their defaults and units."""
    lines = ["parameters (ROS private parameters: _name:=value; defaults in brackets):"]
    for f in fields(cls or NodeParams):
        lines.append(f"  _{f.name} [{f.default!r}]: {PARAM_HELP.get(f.name, '')}")
    return "\n".join(lines)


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
        self.latencies_s: list[float] = []
        #: wall time (s) of each tick's navigator step
        self.step_s: list[float] = []
        self._used: _Stamped | None = None
        self._counted: _Stamped | None = None
        self._active = False
        if p.localization not in ("external", "builtin"):
            raise ValueError(f"~localization must be 'external' or 'builtin', got {p.localization!r}")
        self.localizer: Any = None
        self._localized_world: WorldMap | None = None
        self._localized_scan: _Stamped | None = None
        self.initial_pose = Pose2D(p.initial_x, p.initial_y, p.initial_yaw)
        #: (the node clock's last value, the wall time it took it), for :meth:`wall_stale`
        self._clock: tuple[float, float] | None = None

    # ---- inputs
    def on_scan(self, scan: LaserScan, t: float, wall: float = 0.0) -> None:
        """A new scan, arrived at ``t`` (node clock, s) / ``wall`` (``time.perf_counter``, s). An implausible one
        (too many ranges, too narrow a field of view) raises :class:`~hybridnav.ros.convert.MessageError` and
        stops the robot until a good one comes."""
        p = self.params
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

    def reject_scan(self, reason: str) -> None:
        """The newest scan could not be trusted (inconsistent, all invalid): command zero until a good one comes."""
        self.bad_scan = reason

    def on_odom(self, pose: Pose2D, velocity: Twist, t: float, wall: float = 0.0) -> None:
        """A new odometry pose and velocity, arrived at ``t`` (node clock, s) / ``wall`` (``time.perf_counter``)."""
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

    def on_initial_pose(self, pose: Pose2D) -> None:
        """A new initial pose (map frame): builtin localization starts again around it."""
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
            raise convert.MessageError(f"initial pose {pose} is not finite")
        self.initial_pose = pose
        self.localizer = None

    def localize(self) -> None:
        """Builtin localization: feed the newest scan (once) and odometry to AMCL and keep its map -> odom."""
        if self.params.localization != "builtin" or self.world is None or self.odom is None or self.scan is None:
            return
        from hybridnav.planning.amcl import AmclConfig, AmclPose

        odom_pose, velocity = self.odom.value
        if self.localizer is None or self._localized_world is not self.world:
            self.localizer = AmclPose(self.world, AmclConfig(odom_slip=0.0, odom_scale_sigma=0.0))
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
        self._used = self.scan  # the scan this command is computed from (another may arrive meanwhile)
        stale = self.wall_stale(now, wall) if wall is not None else None
        if stale is not None:
            self.mode = f"watchdog: {stale}"
            cmd = Twist(0.0, 0.0)
        else:
            cmd = self._step(now)
        self._active = not self.mode.startswith(("idle", "watchdog", "reached"))
        if self._active:  # the navigator ran: its compute time
            self.step_s.append(time.perf_counter() - t0)
        return cmd.clamped(*self.limits) if math.isfinite(cmd.v) and math.isfinite(cmd.w) else Twist(0.0, 0.0)

    def _step(self, now: float) -> Twist:
        p = self.params
        self.localize()
        if self.goal is None:
            self.mode = "idle: no goal"
            return Twist(0.0, 0.0)
        if self.world is None:
            self.mode = "idle: no map"
            return Twist(0.0, 0.0)
        if not self._ready:  # before the sensors' checks: a goal off the map is said at once, sensors or not
            if not self._aim(self.goal, self.world):
                return Twist(0.0, 0.0)
            self._ready = True
        if self.bad_scan is not None:
            self.mode = f"stopped: bad scan ({self.bad_scan})"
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

    def _aim(self, goal: tuple[float, float], world: WorldMap) -> bool:
        """Reset the navigator towards ``goal`` on ``world``; a goal on an obstacle of the map (the target object
        as a SLAM map holds it) moves to the nearest free point within 0.5 m; a goal off the map, or with no free
        point near it, stops the robot (mode says why)."""
        from hybridnav.config import ConfigError
        from hybridnav.planning.costmap import free_goal_near

        try:
            self.nav.reset(goal, world, self._rng)
            return True
        except ConfigError as e:
            near = free_goal_near(world, goal)
            if near is None:
                self.mode = f"stopped: {e}"
                self.goal_error = str(e)
                return False
        self.nav.reset(near, world, self._rng)
        self.mode = f"goal moved to the free point ({near[0]:.2f}, {near[1]:.2f}) next to it"
        return True

    def global_path(self) -> np.ndarray | None:
        """The map-based half's current path (P, 2) in the map frame, if it has one."""
        nav = getattr(self.nav, "classical", self.nav)
        path = getattr(nav, "path", None)
        return None if path is None else np.asarray(path)

    def note_published(self, now_wall: float) -> None:
        """Record the latency from a scan's arrival to the publication of the first navigator command computed
        from it (call right after publishing the command of :meth:`step`)."""
        if self._active and self._used is not None and self._used is not self._counted:
            self.latencies_s.append(now_wall - self._used.wall)
            self._counted = self._used

    def latency_summary(self) -> dict[str, float]:
        """Scan arrival -> /cmd_vel publication (ms), and the navigator's own compute time per tick (ms)."""
        from hybridnav.bench import timing_ms

        if not self.latencies_s:
            return {"samples": 0}
        steps = timing_ms(self.step_s)
        return {
            "samples": len(self.latencies_s),
            **timing_ms(self.latencies_s),
            "step_median_ms": steps["median_ms"],
            "step_p95_ms": steps["p95_ms"],
            "rate_hz": self.params.rate_hz,
        }


class Transport(Protocol):
    """What :class:`NavigatorNode` needs of a ROS version: its clock, its publishers and its logging. Times in s
    on the node's clock; poses and paths in the map frame (m, rad)."""

    def now(self) -> float:
        """The node's clock (the sim clock with use_sim_time)."""

    def subscribe(self, topic: str, kind: str, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` for each message of ROS type ``kind`` (e.g. "LaserScan") on ``topic``."""

    def cmd(self, cmd: Twist) -> None:
        """Publish the velocity command."""

    def mode(self, text: str) -> None:
        """Publish the mode (latched)."""

    def path(self, points: np.ndarray, stamp: float) -> None:
        """Publish the global path (latched), points (n, 2)."""

    def map_to_odom(self, tf: Pose2D, stamp: float) -> None:
        """Broadcast the ``map -> odom`` transform on /tf."""

    def info(self, text: str) -> None: ...

    def warn(self, text: str) -> None: ...


class NavigatorNode:
    """The navigator node, the same on ROS 1 and ROS 2: the inputs (scan, odometry, /tf, camera, map, goal and,
    with builtin localization, /initialpose) feed :class:`NavigatorCore`; each tick publishes the command, the
    mode, the global path and, with builtin localization, ``map -> odom``. The transport carries the messages
    (ROS 1 and ROS 2 messages have the same fields, which :mod:`hybridnav.ros.convert` reads)."""

    def __init__(self, params: NodeParams, transport: Transport) -> None:
        self.params, self.transport = params, transport
        self.core = NavigatorCore(params)
        self.builtin = params.localization == "builtin"
        #: the timer and (with publish_on_scan) the scan callback both tick
        self.lock = threading.Lock()
        self.last_pub = -1e9
        self.last_mode = ""
        self.last_path: np.ndarray | None = None
        self._warned: dict[str, float] = {}

    def inputs(self) -> list[tuple[str, str, Callable[[Any], None]]]:
        """(topic, ROS message type, callback) of every subscription."""
        p = self.params
        subs: list[tuple[str, str, Callable[[Any], None]]] = [
            (p.scan_topic, "LaserScan", self.on_scan),
            (p.odom_topic, "Odometry", self.on_odom),
            (p.image_topic, "Image", self.on_image),
            (p.map_topic, "OccupancyGrid", self.on_map),
            (p.goal_topic, "PoseStamped", self.on_goal),
        ]
        if self.builtin:  # this node broadcasts map -> odom itself, and does not listen to /tf
            subs.append(("/initialpose", "PoseWithCovarianceStamped", self.on_initialpose))
        else:
            subs.append(("/tf", "TFMessage", self.on_tf))
        return subs

    def subscribe_all(self) -> None:
        for topic, kind, cb in self.inputs():
            self.transport.subscribe(topic, kind, self.guarded(kind, cb))

    def guarded(self, kind: str, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        """``fn`` with a malformed message logged (throttled per message type) and dropped."""

        def cb(msg: Any) -> None:
            try:
                fn(msg)
            except (convert.MessageError, ValueError, TypeError, AttributeError) as e:
                self.warn_throttled(kind, f"hybridnav: dropped a malformed {kind} message: {e}")

        return cb

    def warn_throttled(self, key: str, text: str, every_s: float = 5.0) -> None:
        """A warning at most every ``every_s`` seconds per ``key`` (one message type must not hide another)."""
        if time.monotonic() - self._warned.get(key, -1e9) > every_s:
            self._warned[key] = time.monotonic()
            self.transport.warn(text)

    # -- inputs
    def on_scan(self, msg: Any) -> None:
        arrived = time.perf_counter()
        try:
            self.core.on_scan(convert.scan_from_msg(msg), self.transport.now(), arrived)
        except convert.MessageError as e:
            self.core.reject_scan(str(e))  # stop now, not when the watchdog notices
            if self.params.publish_on_scan:
                self.tick(timer=False)
            raise
        if self.params.publish_on_scan:
            self.tick(timer=False)

    def on_odom(self, msg: Any) -> None:
        pose, twist = convert.pose_from_msg(msg.pose.pose), convert.twist_from_odom(msg)
        self.core.on_odom(pose, twist, self.transport.now(), time.perf_counter())

    def on_initialpose(self, msg: Any) -> None:
        self.core.on_initial_pose(convert.pose_from_msg(msg.pose.pose))
        self.transport.info(f"hybridnav: initial pose {self.core.initial_pose}")

    def on_tf(self, msg: Any) -> None:
        for t in msg.transforms:
            if t.header.frame_id.lstrip("/") == self.params.map_frame and t.child_frame_id.lstrip("/") == "odom":
                tr, q = t.transform.translation, t.transform.rotation
                self.core.on_map_to_odom(Pose2D(float(tr.x), float(tr.y), convert.yaw_from_quaternion(q)))

    def on_image(self, msg: Any) -> None:
        self.core.on_image(convert.image_from_msg(msg), self.transport.now())

    def on_map(self, msg: Any) -> None:
        from hybridnav.world.maps import grid_world

        self.core.on_map(grid_world(convert.grid_from_msg(msg), "ros_map"))

    def on_goal(self, msg: Any) -> None:
        before = self.core.goal
        self.core.on_goal(float(msg.pose.position.x), float(msg.pose.position.y))
        if self.core.goal != before and self.core.goal is not None:
            self.transport.info(f"hybridnav: goal ({self.core.goal[0]:.2f}, {self.core.goal[1]:.2f})")

    # -- outputs
    def tick(self, timer: bool = True) -> None:
        """One control step; a timer tick is skipped when a scan-driven one went out within this period."""
        with self.lock:
            if timer and self.params.publish_on_scan and time.monotonic() - self.last_pub < 0.9 / self.params.rate_hz:
                return
            self.last_pub = time.monotonic()
            self._tick()

    def _tick(self) -> None:
        core, tr = self.core, self.transport
        now = tr.now()
        try:
            cmd = core.step(now, time.perf_counter())
        except Exception as e:  # never leave the robot moving on an exception
            self.warn_throttled("navigator", f"hybridnav: navigator failed ({e}); stopping")
            cmd, core.mode = Twist(0.0, 0.0), "error"
        tr.cmd(cmd)
        core.note_published(time.perf_counter())
        if self.builtin and core.localizer is not None:
            tr.map_to_odom(core.map_to_odom, now)
        self._publish_mode()
        path = core.global_path()
        if path is not None and path is not self.last_path:
            tr.path(path, now)
            self.last_path = path

    def _publish_mode(self) -> None:
        if self.core.mode != self.last_mode:
            self.transport.mode(self.core.mode)
            self.last_mode = self.core.mode

    def watchdog(self) -> str | None:
        """On the wall clock: when no tick went out for 1.5 periods and the inputs or the clock have stopped,
        publish zero (mode ``watchdog: ...``); returns why, or None."""
        with self.lock:
            if time.monotonic() - self.last_pub < 1.5 / self.params.rate_hz:
                return None
            stale = self.core.wall_stale(self.transport.now(), time.perf_counter())
            if stale is None:
                return None
            self.transport.cmd(Twist(0.0, 0.0))
            self.core.mode = f"watchdog: {stale}"
            self._publish_mode()
            return stale

    def shutdown(self, pause_s: float = 0.0) -> None:
        """Zero commands on the way out; the latency summary logged and written to ``stats_file``."""
        for _ in range(3):
            self.transport.cmd(Twist(0.0, 0.0))
            if pause_s:
                time.sleep(pause_s)
        summary = self.core.latency_summary()
        self.transport.info(f"hybridnav: scan-to-cmd_vel latency {json.dumps(summary)}")
        if self.params.stats_file:
            from hybridnav.io import atomic_write_text

            atomic_write_text(self.params.stats_file, json.dumps({"latency": summary, "mode": self.core.mode}))
