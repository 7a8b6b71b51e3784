"""``hybridnav ros navigate``: :class:`~hybridnav.ros.node.NavigatorNode` on ROS 1 (rospy): a rospy timer on the
node's clock ticks it, and a wall-clock thread publishes zeros when that clock stops (a simulator that died stops
/clock, and with it rospy's timers)."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from hybridnav.ros.node import NavigatorNode, NodeParams
from hybridnav.types import Pose2D, Twist


class RospyTransport:
    """:class:`~hybridnav.ros.node.Transport` over rospy."""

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
        t = self.gm.TransformStamped()
        t.header.frame_id, t.header.stamp, t.child_frame_id = self.params.map_frame, self.rospy.Time.now(), "odom"
        t.transform.translation.x, t.transform.translation.y = tf.x, tf.y
        t.transform.rotation.z, t.transform.rotation.w = math.sin(tf.theta / 2), math.cos(tf.theta / 2)
        self._tf.publish(self.tfm.TFMessage(transforms=[t]))

    def info(self, text: str) -> None:
        self.rospy.loginfo(text)

    def warn(self, text: str) -> None:
        self.rospy.logwarn(text)


def run_node(argv: list[str] | None = None) -> int:
    """Start the node (blocks until ROS shuts down)."""
    from hybridnav.ros import import_rospy, require_master

    rospy = import_rospy()
    require_master()
    rospy.init_node("hybridnav_navigator", argv=argv)
    params = NodeParams.from_ros(rospy)
    node = NavigatorNode(params, RospyTransport(rospy, params))
    node.subscribe_all()
    rospy.on_shutdown(node.shutdown)
    rospy.Timer(rospy.Duration(1.0 / params.rate_hz), lambda event: node.tick(timer=True))

    def wall_watchdog() -> None:
        period = 1.0 / params.rate_hz
        while not rospy.is_shutdown():
            time.sleep(period)
            stale = node.watchdog()
            if stale is not None:
                rospy.logwarn_throttle(5.0, f"hybridnav: {stale}; commanding zero")

    threading.Thread(target=wall_watchdog, name="hybridnav-wall-watchdog", daemon=True).start()
    rospy.loginfo(f"hybridnav: {params.method} navigator up; waiting for a goal on {params.goal_topic}")
    rospy.spin()
    return 0
