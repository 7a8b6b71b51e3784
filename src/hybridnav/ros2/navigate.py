"""``hybridnav ros2 navigate``: the navigator as a ROS 2 node, over DDS (no rclpy), with the ROS 1 node's core.

The same logic as ``hybridnav ros navigate`` (:class:`hybridnav.node.node.NavigatorCore`: the navigator, the
watchdog on the node's and the wall clock, the scan checks, the goal radius) on ROS 2 topics: ``/scan``
(sensor_msgs/LaserScan, sensor-data QoS), ``/odom`` (nav_msgs/Odometry), ``/tf`` (``map -> odom``), the camera
(sensor-data QoS), ``/map`` and the goal (transient local, as a map server and a latched goal publish them) in;
``/cmd_vel`` (geometry_msgs/Twist, reliable), ``~/mode`` (std_msgs/String) and ``~/path`` (nav_msgs/Path) out.
Nav2's interfaces (:mod:`hybridnav.ros2.nav2`): goals also on ``/goal_pose`` and as NavigateToPose actions on
``/navigate_to_pose``; the plan on ``/plan``, the costmap on ``/global_costmap/costmap``.

Parameters: the ROS 1 node's (:class:`~hybridnav.node.node.NodeParams`, without the leading ``~``), Nav2's
(:class:`~hybridnav.node.params.Nav2Params`), and ``use_sim_time`` (the node's clock is ``/clock``),
from ``--params-file FILE`` (ROS 2's layout:
``NODE: {ros__parameters: {...}}`` or ``/**: ...``) and ``-p name:=value`` (later ones win).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from hybridnav.node.node import NavigatorNode
from hybridnav.node.params import NodeParams, ros2_params
from hybridnav.types import Pose2D, Twist

log = logging.getLogger(__name__)

NODE_NAME = "hybridnav_navigator"
#: the inputs only the newest of which counts (the others, stale, are dropped and counted)
LATEST_ONLY = frozenset({"LaserScan", "Image"})


def parse_params(
    params_file: str | None, overrides: list[str], node: str = NODE_NAME, cls: type[Any] | None = None
) -> tuple[Any, bool]:
    """The node's parameters (a ``cls``: :class:`~hybridnav.node.params.Nav2Params` by default) from a ROS 2
    parameters file and ``name:=value`` overrides; and use_sim_time."""
    from hybridnav.node.params import Nav2Params

    return ros2_params(cls or Nav2Params, params_file, overrides, node)


def _ros2_names(p: NodeParams) -> dict[str, str]:
    """ROS 1's private names (``~mode``) as ROS 2's (``~/mode``)."""
    return {
        k: ("~/" + v[1:].lstrip("/") if v.startswith("~") else v)
        for k, v in (("mode", p.mode_topic), ("path", p.path_topic), ("stats", p.stats_topic))
    }


class DdsTransport:
    """:class:`~hybridnav.node.node.Transport` over DDS (:class:`~hybridnav.ros2.transport.Ros2Node`), with ROS 2's
    QoS: sensor data for the scan and the camera, transient local for the map and the goal. The path goes out on
    ``~/path`` and on the Nav2 params' ``plan_topic``."""

    def __init__(self, params: NodeParams, sim_time: bool) -> None:
        from hybridnav.ros2 import msgs
        from hybridnav.ros2.transport import LATCHED, SENSOR, Ros2Node

        self.msgs, self.params, self.sim_time = msgs, params, sim_time
        self.node = Ros2Node(NODE_NAME)
        names = _ros2_names(params)
        self.types: dict[str, tuple[type, str]] = {
            "LaserScan": (msgs.LaserScan, SENSOR),
            "Odometry": (msgs.Odometry, "default"),
            "TFMessage": (msgs.TFMessage, "default"),
            "Image": (msgs.Image, SENSOR),
            "OccupancyGrid": (msgs.OccupancyGrid, LATCHED),
            "PoseStamped": (msgs.PoseStamped, LATCHED),
            # RViz2's 2D Goal Pose publishes volatile: a transient-local reader would not match it (DDS's
            # durability rule), a volatile one matches both
            "GoalPose": (msgs.PoseStamped, "default"),
            "PoseWithCovarianceStamped": (msgs.PoseWithCovarianceStamped, "default"),
        }
        self._cmd = self.node.publisher(params.cmd_topic, msgs.Twist)
        self._mode = self.node.publisher(names["mode"], msgs.String, LATCHED)
        self._stats = self.node.publisher(names["stats"], msgs.String)
        self._paths = [self.node.publisher(names["path"], msgs.Path, LATCHED)]
        plan = getattr(params, "plan_topic", "")
        if plan and plan != names["path"]:
            self._paths.append(self.node.publisher(plan, msgs.Path, LATCHED))
        self._tf = self.node.publisher("/tf", msgs.TFMessage) if params.localization == "builtin" else None
        self.clock = 0.0
        if sim_time:
            self.node.subscribe("/clock", msgs.Clock, self._on_clock, SENSOR)

    def _on_clock(self, m: Any) -> None:
        self.clock = self.msgs.seconds(m.clock)

    def now(self) -> float:
        return self.clock if self.sim_time else time.time()

    def subscribe(self, topic: str, kind: str, callback: Any) -> None:
        cls, profile = self.types[kind]
        # the controller acts on the newest scan and frame; older ones that queued while it ran are dropped
        self.node.subscribe(topic, cls, callback, profile, latest=kind in LATEST_ONLY)

    def dropped(self) -> dict[str, int]:
        """Per topic, the stale scans and frames dropped so far."""
        return dict(self.node.dropped)

    def other_publishers(self, topic: str) -> int:
        """Other nodes' writers on ``topic``, by DDS discovery."""
        return self.node.other_writers(topic)

    def cmd(self, cmd: Twist) -> None:
        m = self.msgs
        self._cmd(m.Twist(linear=m.Vector3(x=float(cmd.v)), angular=m.Vector3(z=float(cmd.w))))

    def mode(self, text: str) -> None:
        self._mode(self.msgs.String(data=text))

    def path(self, points: Any, stamp: float) -> None:
        m = self.msgs
        header = m.Header(stamp=m.stamp(stamp), frame_id=self.params.map_frame)
        poses = [m.PoseStamped(header=header, pose=m.Pose(position=m.Point(x=float(x), y=float(y)))) for x, y in points]
        for pub in self._paths:
            pub(m.Path(header=header, poses=poses))

    def map_to_odom(self, tf: Pose2D, stamp: float) -> None:
        if self._tf is None:
            return
        m = self.msgs
        t = m.transform_stamped(self.params.map_frame, "odom", tf.x, tf.y, tf.theta, m.stamp(stamp))
        self._tf(m.TFMessage(transforms=[t]))

    def stats(self, text: str) -> None:
        self._stats(self.msgs.String(data=text))

    def info(self, text: str) -> None:
        log.info("%s", text)

    def warn(self, text: str) -> None:
        log.warning("%s", text)

    def close(self) -> None:
        self.node.close()


class Nav2NavigatorNode(NavigatorNode):
    """The navigator node with Nav2's interfaces (:class:`~hybridnav.ros2.nav2.Nav2Interface`): goals on
    ``goal_topic`` and ``goal_pose_topic`` ("" turns either off) and the NavigateToPose action."""

    def __init__(self, params: NodeParams, transport: DdsTransport) -> None:
        from hybridnav.ros2.nav2 import Nav2Interface

        super().__init__(params, transport)
        self.nav2 = Nav2Interface(self, transport)
        # other nodes' writers on the command topic (a second navigator, a teleop): checked every 2 s
        self._rivals_checked = time.monotonic()

    def inputs(self) -> list[tuple[str, str, Any]]:
        subs = [s for s in super().inputs() if s[0]]
        extra = getattr(self.params, "goal_pose_topic", "")
        if extra and extra != self.params.goal_topic:
            subs.append((extra, "GoalPose", self.on_goal))
        return subs

    def on_goal(self, msg: Any) -> None:
        frame = str(msg.header.frame_id).lstrip("/")
        if frame and frame != self.params.map_frame:
            raise ValueError(f"goal in frame {frame!r}; hybridnav takes goals in the map frame")
        before = self.core.goal
        super().on_goal(msg)
        if self.core.goal != before:
            self.nav2.on_topic_goal()

    def tick(self, timer: bool = True) -> None:
        super().tick(timer)
        self.nav2.tick()
        now = time.monotonic()
        if now - self._rivals_checked >= 2.0:  # DDS discovery's own reader: cheap enough for the control thread
            self._rivals_checked = now
            self.check_rivals()


def run_node2(params: NodeParams, sim_time: bool = False, stop: threading.Event | None = None) -> int:
    """Run the navigator node (:class:`Nav2NavigatorNode`) on ROS 2 until SIGINT / SIGTERM (or ``stop``): a tick
    every control period on the wall clock; a zero Twist on the way out."""
    transport = DdsTransport(params, sim_time)
    node = Nav2NavigatorNode(params, transport)
    log.info("hybridnav: navigator warmed up in %.2f s", node.core.warm_up())
    node.subscribe_all()
    from hybridnav.procs import stop_on_signals

    stop = stop_on_signals(stop)
    sources = [t for t in (params.goal_topic, getattr(params, "goal_pose_topic", "")) if t]
    if getattr(params, "action_name", ""):
        sources.append(f"the action {params.action_name}")  # type: ignore[attr-defined]
    log.info("hybridnav: %s navigator up on ROS 2 (DDS); waiting for a goal on %s", params.method, ", ".join(sources))
    period = 1.0 / params.rate_hz
    next_t = time.monotonic()
    while not stop.is_set():
        next_t += period
        node.tick(timer=True)
        delay = next_t - time.monotonic()
        if delay > 0:
            stop.wait(delay)
        else:
            next_t = time.monotonic()
    node.shutdown(pause_s=0.02)
    transport.close()
    return 0
