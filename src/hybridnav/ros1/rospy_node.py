"""``hybridnav ros navigate``: :class:`~hybridnav.node.node.NavigatorNode` on ROS 1 (rospy), with move_base's action
(:mod:`hybridnav.ros1.move_base`): a rospy timer on the node's clock ticks it, and a wall-clock thread publishes zeros
when that clock stops (a simulator that died stops /clock, and with it rospy's timers)."""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import numpy as np

from hybridnav.node.params import NodeParams, ros1_params
from hybridnav.ros1.messages import transform_stamped
from hybridnav.types import Pose2D, Twist


class RospyTransport:
    """:class:`~hybridnav.node.node.Transport` over rospy."""

    def __init__(self, rospy: Any, params: NodeParams) -> None:
        import geometry_msgs.msg as gm
        import nav_msgs.msg as nm
        import sensor_msgs.msg as sm
        import std_msgs.msg as stdm
        import tf2_msgs.msg as tfm

        self.rospy, self.params = rospy, params
        self.gm, self.nm, self.stdm, self.tfm = gm, nm, stdm, tfm
        self.types = {
            "LaserScan": sm.LaserScan,
            "Odometry": nm.Odometry,
            "TFMessage": tfm.TFMessage,
            "Image": sm.Image,
            "OccupancyGrid": nm.OccupancyGrid,
            "PoseStamped": gm.PoseStamped,
            "PoseWithCovarianceStamped": gm.PoseWithCovarianceStamped,
        }
        self._cmd = rospy.Publisher(params.cmd_topic, gm.Twist, queue_size=1)
        self._mode = rospy.Publisher(params.mode_topic, stdm.String, queue_size=1, latch=True)
        self._path = rospy.Publisher(params.path_topic, nm.Path, queue_size=1, latch=True)
        self._stats = rospy.Publisher(params.stats_topic, stdm.String, queue_size=1)
        self._tf = rospy.Publisher("/tf", tfm.TFMessage, queue_size=10) if params.localization == "builtin" else None

    def now(self) -> float:
        return float(self.rospy.get_time())

    def subscribe(self, topic: str, kind: str, callback: Any) -> None:
        extra: dict[str, Any] = {"queue_size": 10 if kind == "TFMessage" else 1}
        if kind == "Image":
            extra["buff_size"] = 2**22
        if kind == "PoseWithCovarianceStamped":
            extra = {}
        self.rospy.Subscriber(topic, self.types[kind], callback, **extra)

    def cmd(self, cmd: Twist) -> None:
        t = self.gm.Twist()
        t.linear.x, t.angular.z = float(cmd.v), float(cmd.w)
        self._cmd.publish(t)

    def mode(self, text: str) -> None:
        self._mode.publish(self.stdm.String(data=text))

    def path(self, points: np.ndarray, stamp: float) -> None:
        msg = self.nm.Path()
        msg.header.frame_id = self.params.map_frame
        msg.header.stamp = self.rospy.Time.now()
        for x, y in points:
            ps = self.gm.PoseStamped()
            ps.header.frame_id = self.params.map_frame
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        self._path.publish(msg)

    def map_to_odom(self, tf: Pose2D, stamp: float) -> None:
        if self._tf is None:
            return
        t = transform_stamped(self.gm, self.params.map_frame, "odom", tf.x, tf.y, tf.theta, self.rospy.Time.now())
        self._tf.publish(self.tfm.TFMessage(transforms=[t]))

    def other_publishers(self, topic: str) -> int:
        """Other nodes publishing on ``topic``, by the master's system state (an XML-RPC call: not for the control
        thread)."""
        import rosgraph

        me = self.rospy.get_name()
        name = self.rospy.resolve_name(topic)
        try:
            publishers, _, _ = rosgraph.Master(me).getSystemState()
        except Exception:  # the master is gone: nothing to tell
            return 0
        return sum(len([n for n in nodes if n != me]) for t, nodes in publishers if t == name)

    def dropped(self) -> dict[str, int]:
        """rospy drops what exceeds a subscriber's queue (1 here) without counting it."""
        return {}

    def stats(self, text: str) -> None:
        self._stats.publish(self.stdm.String(data=text))

    def info(self, text: str) -> None:
        self.rospy.loginfo(text)

    def warn(self, text: str) -> None:
        self.rospy.logwarn(text)


def run_node(argv: list[str] | None = None) -> int:
    """Start the node (blocks until ROS shuts down)."""
    from hybridnav.node.params import MoveBaseParams
    from hybridnav.ros1 import import_rospy, require_master
    from hybridnav.ros1.move_base import MoveBaseNavigatorNode

    rospy = import_rospy()
    require_master()
    rospy.init_node("hybridnav_navigator", argv=argv)
    params = ros1_params(MoveBaseParams, rospy)
    node = MoveBaseNavigatorNode(params, RospyTransport(rospy, params), rospy)
    rospy.loginfo(f"hybridnav: navigator warmed up in {node.core.warm_up():.2f} s")
    node.subscribe_all()
    rospy.on_shutdown(node.shutdown)
    rospy.Timer(rospy.Duration(1.0 / params.rate_hz), lambda event: node.tick(timer=True))

    def wall_watchdog() -> None:
        period = 1.0 / params.rate_hz
        checked = time.monotonic()
        while not rospy.is_shutdown():
            time.sleep(period)
            stale = node.watchdog()
            if stale is not None:
                rospy.logwarn_throttle(5.0, f"hybridnav: {stale}; commanding zero")
            if time.monotonic() - checked >= 2.0:  # other publishers on the command topic, from the master
                checked = time.monotonic()
                node.check_rivals()

    threading.Thread(target=wall_watchdog, name="hybridnav-wall-watchdog", daemon=True).start()
    rospy.loginfo(f"hybridnav: {params.method} navigator up; waiting for a goal on {params.goal_topic}")
    rospy.spin()
    return 0


def run_slam_node(argv: list[str] | None = None) -> int:
    """The live SLAM node on ROS 1 (blocks until ROS shuts down, then writes the final map to ``~out``)."""
    from hybridnav.node import convert
    from hybridnav.node.slam import SlamCore, SlamNodeParams, warm_up
    from hybridnav.ros1 import import_rospy, require_master

    rospy = import_rospy()
    require_master()
    import geometry_msgs.msg as gm
    import nav_msgs.msg as nm
    import sensor_msgs.msg as sm
    import tf2_msgs.msg as tfm

    rospy.init_node("hybridnav_slam", argv=argv)
    params = ros1_params(SlamNodeParams, rospy)
    map_pub = rospy.Publisher(params.map_topic, nm.OccupancyGrid, queue_size=1, latch=True)
    tf_pub = rospy.Publisher("/tf", tfm.TFMessage, queue_size=10)

    def publish_map(grid: Any, stamp: float) -> None:
        msg = nm.OccupancyGrid()
        msg.header.frame_id, msg.header.stamp = params.map_frame, rospy.Time.from_sec(stamp)
        h, w = grid.probability.shape
        msg.info.resolution, msg.info.width, msg.info.height = float(grid.resolution), w, h
        msg.info.origin.position.x, msg.info.origin.position.y = float(grid.origin[0]), float(grid.origin[1])
        msg.info.origin.orientation.w = 1.0
        msg.data = convert.grid_to_msg_fields(grid.occupied(), ~grid.free()).tolist()
        map_pub.publish(msg)

    def publish_tf(tf: Pose2D, stamp: float) -> None:
        t = transform_stamped(gm, params.map_frame, params.odom_frame, tf.x, tf.y, tf.theta, rospy.Time.from_sec(stamp))
        tf_pub.publish(tfm.TFMessage(transforms=[t]))

    warm = warm_up(params)  # before the first scan: a fresh install compiles the kernels here, not mid-drive
    rospy.loginfo(f"hybridnav slam: kernels ready in {warm['s']:.1f} s")
    import std_msgs.msg as stdm

    stats_pub = rospy.Publisher(params.stats_topic, stdm.String, queue_size=1) if params.stats_period_s > 0 else None
    core = SlamCore(params, publish_map, publish_tf, None if stats_pub is None else lambda t: stats_pub.publish(t))

    def guarded(fn: Any) -> Any:
        def cb(msg: Any) -> None:
            try:
                fn(msg)
            except convert.MessageError as e:
                rospy.logwarn_throttle(5.0, f"hybridnav slam: dropped a message: {e}")

        return cb

    def on_tf(m: Any) -> None:
        for t in m.transforms:
            if t.header.frame_id.lstrip("/") == params.odom_frame and t.child_frame_id.lstrip("/") == params.base_frame:
                tr = t.transform.translation
                yaw = convert.yaw_from_quaternion(t.transform.rotation)
                core.on_odom(Pose2D(float(tr.x), float(tr.y), yaw), t.header.stamp.to_sec())

    def on_scan(m: Any) -> None:
        core.on_scan(convert.scan_from_msg(m), m.header.stamp.to_sec())

    def on_odom(m: Any) -> None:
        core.on_odom(convert.pose_from_msg(m.pose.pose), m.header.stamp.to_sec())

    rospy.Subscriber(params.scan_topic, sm.LaserScan, guarded(on_scan), queue_size=5)
    if params.odom_source == "odom":
        rospy.Subscriber(params.odom_topic, nm.Odometry, guarded(on_odom), queue_size=50)
    else:
        rospy.Subscriber("/tf", tfm.TFMessage, guarded(on_tf), queue_size=50)
    core.start()
    rospy.loginfo(f"hybridnav slam up: {params.scan_topic} in, {params.map_topic} and {params.map_frame} -> "
                  f"{params.odom_frame} out")  # fmt: skip
    rospy.spin()
    summary = core.shutdown()
    rospy.loginfo(f"hybridnav slam: {json.dumps(summary)}")
    if params.out:
        print(f"hybridnav slam: wrote {params.out}/map.yaml", flush=True)
    return 0
