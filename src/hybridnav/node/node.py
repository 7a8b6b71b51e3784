"""The navigator node of ``hybridnav ros navigate`` and ``ros2 navigate``: any hybridnav navigator (default: the
paper's hybrid) as a ROS node, over a :class:`Transport` (ROS 1: :mod:`hybridnav.ros1`; ROS 2: :mod:`hybridnav.ros2`).

Subscribes (names are ROS parameters, defaults for a TurtleBot3 / Limo):

- ``~scan_topic`` (``/scan``, sensor_msgs/LaserScan): resampled by angle to the policy's beams
- ``~odom_topic`` (``/odom``, nav_msgs/Odometry): pose and velocity; a ``map -> odom`` transform on ``/tf``
  (AMCL, a SLAM node) is composed with it when present
- ``~image_topic`` (``/camera/image_raw``, sensor_msgs/Image, rgb8 / bgr8 / rgba8 / bgra8 / mono8)
- ``~map_topic`` (``/map``, nav_msgs/OccupancyGrid): what the map-based half plans on (or ``~world``: a
  built-in map or a world file, when there is no map server; or ``~mapless``: no map, a blank one of the odom
  frame around the robot and the goal, the costmap built from the scans)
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
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from hybridnav.node import checks, convert
from hybridnav.node.core import NavigatorCore
from hybridnav.node.params import NodeParams
from hybridnav.types import Pose2D, Twist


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

    def stats(self, text: str) -> None:
        """Publish the node's figures (JSON) on the stats topic."""

    def dropped(self) -> dict[str, int]:
        """Per topic, the stale messages dropped so far (newer ones came while the node was busy), where the
        transport can tell."""

    def other_publishers(self, topic: str) -> int:
        """How many other nodes publish on ``topic`` now (by discovery, or by asking the ROS master)."""

    def info(self, text: str) -> None: ...

    def warn(self, text: str) -> None: ...


class NavigatorNode:
    """The navigator node, the same on ROS 1 and ROS 2: the inputs (scan, odometry, /tf, camera, map, goal and,
    with builtin localization, /initialpose) feed :class:`NavigatorCore`; each tick publishes the command, the
    mode, the global path and, with builtin localization, ``map -> odom``. The transport carries the messages
    (ROS 1 and ROS 2 messages have the same fields, which :mod:`hybridnav.node.convert` reads)."""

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
        self.last_stats = time.monotonic()
        #: warnings given (each throttled message counts once)
        self.warnings = 0
        #: other nodes publishing on the command topic, where the transport can tell (ROS 2)
        self.rivals = 0
        #: the transport's dropped counts at the last stats
        self._dropped: dict[str, int] = {}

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
            self.warnings += 1
            self.transport.warn(text)

    # -- inputs
    def on_scan(self, msg: Any) -> None:
        arrived = time.perf_counter()
        try:
            said, drop = checks.scan_frame(_frame(msg), self.params.map_frame)
            if drop:
                raise convert.MessageError(said)
            if said is not None:
                self.warn_throttled("scan-frame", f"hybridnav: {said}", every_s=60.0)
            self.core.on_scan(convert.scan_from_msg(msg), self.transport.now(), arrived, convert.stamp_of(msg))
        except convert.MessageError as e:
            self.core.reject_scan(str(e))  # stop now, not when the watchdog notices
            if self.params.publish_on_scan:
                self.tick(timer=False)
            raise
        if self.params.publish_on_scan:
            self.tick(timer=False)

    def on_odom(self, msg: Any) -> None:
        said, drop = checks.odom_frames(_frame(msg), str(getattr(msg, "child_frame_id", "")), self.params.map_frame)
        if drop:
            raise convert.MessageError(said)
        if said is not None:
            self.warn_throttled("odom-frame", f"hybridnav: {said}", every_s=60.0)
        pose, twist = convert.pose_from_msg(msg.pose.pose), convert.twist_from_odom(msg)
        self.core.on_odom(pose, twist, self.transport.now(), time.perf_counter(), convert.stamp_of(msg))

    def on_initialpose(self, msg: Any) -> None:
        self.core.on_initial_pose(convert.pose_from_msg(msg.pose.pose), convert.pose_spread_from_msg(msg.pose))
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

        why = checks.map_frame_of(_frame(msg), self.params.map_frame)
        if why is not None:
            raise convert.MessageError(why)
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
        while core.notices:
            key, text = core.notices.popleft()
            self.warn_throttled(key, f"hybridnav: {text}")
        if self.builtin and core.localizer is not None:
            tr.map_to_odom(core.map_to_odom, now)
        self._publish_mode()
        path = core.global_path()
        if path is not None and path is not self.last_path:
            tr.path(path, now)
            self.last_path = path
        period = self.params.stats_period_s
        if period > 0 and time.monotonic() - self.last_stats >= period:
            self.last_stats = time.monotonic()
            dropped = tr.dropped()
            self._say_dropped(dropped)
            report = {**core.figures.report(core.mode), "warnings": self.warnings, "cmd_rivals": self.rivals}
            tr.stats(json.dumps({**report, "dropped": dropped}))

    def check_rivals(self) -> None:
        """Other publishers on the command topic (a second navigator, a teleop) are said, not silently fought; their
        count goes out in the figures (``cmd_rivals``). Call it every few seconds (ROS 1: off the control thread,
        as it asks the master)."""
        self.rivals = self.transport.other_publishers(self.params.cmd_topic)
        if self.rivals:
            self.warn_throttled(
                "rivals", f"hybridnav: {self.rivals} other publisher(s) on {self.params.cmd_topic} (another "
                "navigator, a teleop?): both reach the same base; stop the other one", every_s=10.0,
            )  # fmt: skip

    def _say_dropped(self, dropped: dict[str, int]) -> None:
        """A warning (throttled) when stale inputs were dropped since the last stats: the node runs behind them."""
        new = {k: v - self._dropped.get(k, 0) for k, v in dropped.items() if v > self._dropped.get(k, 0)}
        self._dropped = dict(dropped)
        if new:
            what = ", ".join(f"{n} on {topic}" for topic, n in sorted(new.items()))
            self.warn_throttled(
                "dropped", f"hybridnav: dropped stale messages ({what}): they came faster than the node handles "
                "them; it acts on the newest of each", every_s=30.0,
            )  # fmt: skip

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


def _frame(msg: Any) -> str:
    """A message's header frame id ("" without one)."""
    return str(getattr(getattr(msg, "header", None), "frame_id", "") or "")
