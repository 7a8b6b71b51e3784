"""``hybridnav bench slam-replay`` on ROS 2 (:class:`Ros2Player`): the drive published over DDS into ``ros2 slam``
(:mod:`hybridnav.node.replay` runs it and measures)."""

from __future__ import annotations

import pathlib

import numpy as np

from hybridnav.node.replay import StatsHeard


class Ros2Player(StatsHeard):
    """:class:`~hybridnav.node.replay.Player` over DDS (the domain of ``ROS_DOMAIN_ID``)."""

    up_marker = "slam up on ROS 2"

    def __init__(self, out: pathlib.Path) -> None:
        from hybridnav.ros2 import msgs as M
        from hybridnav.ros2.transport import SENSOR, Ros2Node

        self.M = M
        self.node = Ros2Node("hybridnav_replay")
        self.scan = self.node.publisher("/scan", M.LaserScan, SENSOR)
        self.odom = self.node.publisher("/odom", M.Odometry)
        StatsHeard.__init__(self)
        self.node.subscribe("/hybridnav_slam/stats", M.String, self._on_stats)

    def send(
        self, t: float, ranges: np.ndarray, angles: np.ndarray, odom: np.ndarray, rmax: float, rmin: float
    ) -> None:
        from hybridnav.geometry import quaternion_from_yaw

        M = self.M
        st = M.stamp(float(t))
        qx, qy, qz, qw = quaternion_from_yaw(float(odom[2]))
        pose = M.Pose(
            position=M.Point(x=float(odom[0]), y=float(odom[1])), orientation=M.Quaternion(x=qx, y=qy, z=qz, w=qw)
        )
        self.odom(M.Odometry(header=M.Header(stamp=st, frame_id="odom"), child_frame_id="base_link",
                             pose=M.PoseWithCovariance(pose=pose)))  # fmt: skip
        r = np.where(np.isfinite(ranges), ranges, np.inf).astype(np.float32)
        inc = float(angles[1] - angles[0]) if len(angles) > 1 else 0.0
        self.scan(M.LaserScan(header=M.Header(stamp=st, frame_id="laser"), angle_min=float(angles[0]),
                              angle_max=float(angles[-1]), angle_increment=inc, range_min=float(rmin),
                              range_max=float(rmax), ranges=r))  # fmt: skip

    def command(self, params: dict[str, str], flags: list[str]) -> list[str]:
        return ["ros2", "slam", *flags, *[a for k, v in params.items() for a in ("-p", f"{k}:={v}")]]

    def close(self) -> None:
        self.node.close()
