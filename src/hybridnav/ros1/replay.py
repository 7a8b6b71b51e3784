"""``hybridnav bench slam-replay --ros 1`` (:class:`Ros1Player`): the drive published with rospy, at its recorded
instants, into ``ros slam`` on a roscore of the replay's own (:mod:`hybridnav.node.replay` runs it and measures);
what ``rosbag play`` of the drive's bag does, with every message counted."""

from __future__ import annotations

import pathlib

import numpy as np

from hybridnav.node.replay import StatsHeard
from hybridnav.ros1 import import_rospy


class Ros1Player(StatsHeard):
    """:class:`~hybridnav.node.replay.Player` over ROS 1 (a roscore of its own,
    :class:`~hybridnav.ros1.master.OwnMaster`)."""

    up_marker = "hybridnav slam up:"

    def __init__(self, out: pathlib.Path) -> None:
        from hybridnav.ros1.master import OwnMaster

        self.rospy = rospy = import_rospy()
        self.master = OwnMaster(out / "ros")
        rospy.init_node("hybridnav_replay", disable_signals=True)
        import nav_msgs.msg as nm
        import sensor_msgs.msg as sm
        import std_msgs.msg as stdm

        self.nm, self.sm = nm, sm
        # queues long enough that a publisher never drops: a drop would count as the node's loss
        self.scan = rospy.Publisher("/scan", sm.LaserScan, queue_size=100)
        self.odom = rospy.Publisher("/odom", nm.Odometry, queue_size=100)
        StatsHeard.__init__(self)
        rospy.Subscriber("/hybridnav_slam/stats", stdm.String, self._on_stats)

    def send(
        self, t: float, ranges: np.ndarray, angles: np.ndarray, odom: np.ndarray, rmax: float, rmin: float
    ) -> None:
        from hybridnav.geometry import quaternion_from_yaw

        st = self.rospy.Time.from_sec(float(t))
        o = self.nm.Odometry()
        o.header.stamp, o.header.frame_id, o.child_frame_id = st, "odom", "base_link"
        o.pose.pose.position.x, o.pose.pose.position.y = float(odom[0]), float(odom[1])
        q = o.pose.pose.orientation
        q.x, q.y, q.z, q.w = quaternion_from_yaw(float(odom[2]))
        self.odom.publish(o)
        s = self.sm.LaserScan()
        s.header.stamp, s.header.frame_id = st, "laser"
        s.angle_min, s.angle_max = float(angles[0]), float(angles[-1])
        s.angle_increment = float(angles[1] - angles[0]) if len(angles) > 1 else 0.0
        s.range_min, s.range_max = float(rmin), float(rmax)
        s.ranges = np.where(np.isfinite(ranges), ranges, np.inf).astype(np.float32).tolist()
        self.scan.publish(s)

    def command(self, params: dict[str, str], flags: list[str]) -> list[str]:
        return ["ros", "slam", *flags, *[f"_{k}:={v}" for k, v in params.items()]]

    def close(self) -> None:
        self.rospy.signal_shutdown("the replay ended")
        self.master.close()
