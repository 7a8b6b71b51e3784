"""``hybridnav soak --ros 2``: the mission's side of ROS 2 (:class:`Ros2Link`): a DDS participant with the
subscriptions and publishers :class:`~hybridnav.node.mission.Mission` needs, a NavigateToPose client, and the
``ros2 sim`` / ``ros2 navigate`` / ``ros2 slam`` command lines (node parameters as ``-p name:=value``)."""

from __future__ import annotations

import math
import pathlib
import time
from collections.abc import Callable
from typing import Any

from hybridnav.ros2 import action as A
from hybridnav.ros2 import msgs as M
from hybridnav.ros2.sim import TELEPORT_TOPIC


class Ros2Link:
    """:class:`~hybridnav.node.mission.MissionLink` over DDS (the domain of ``ROS_DOMAIN_ID``)."""

    ros = 2

    def __init__(self, out: pathlib.Path) -> None:
        from hybridnav.ros2.transport import Ros2Node

        self.node = Ros2Node("hybridnav_soak")
        self.client = A.NavigateToPoseClient(self.node)
        self._teleport = self.node.publisher(TELEPORT_TOPIC, M.PoseStamped)
        self._initialpose = self.node.publisher("/initialpose", M.PoseWithCovarianceStamped)

    def subscribe(self, topic: str, kind: str, callback: Callable[[Any], None], qos: str = "reliable") -> None:
        from hybridnav.ros2.transport import DEFAULT, LATCHED, SENSOR

        profile = {"latched": LATCHED, "sensor": SENSOR}.get(qos, DEFAULT)
        cls = {"String": M.String, "LaserScan": M.LaserScan, "Odometry": M.Odometry, "Twist": M.Twist}[kind]
        self.node.subscribe(topic, cls, callback, profile)

    def teleport(self, x: float, y: float, yaw: float) -> None:
        header = M.Header(stamp=M.stamp(time.time()), frame_id="map")
        self._teleport(M.PoseStamped(header=header, pose=_pose(x, y, yaw)))

    def initial_pose(self, x: float, y: float, yaw: float, covariance: list[float]) -> None:
        self._initialpose(M.PoseWithCovarianceStamped(
            header=M.Header(stamp=M.stamp(time.time()), frame_id="map"),
            pose=M.PoseWithCovariance(pose=_pose(x, y, yaw), covariance=covariance),
        ))  # fmt: skip

    def send_goal(self, x: float, y: float, timeout_s: float) -> tuple[Any, bool]:
        return self.client.send_goal(x, y, 0.0, timeout_s=timeout_s)

    def result(self, handle: Any, timeout_s: float) -> tuple[str, str] | None:
        got = self.client.result(handle, timeout_s=timeout_s)
        if got is None:
            return None
        status, result = got
        return A.STATUS_NAMES.get(status, str(status)), str(result.error_msg)

    def cancel(self, handle: Any) -> None:
        self.client.cancel(handle)

    def command(self, what: str, params: dict[str, str], flags: list[str]) -> list[str]:
        name = {"sim": "sim", "navigator": "navigate", "slam": "slam"}[what]
        extra = ["--no-goal"] if what == "sim" else []  # the mission sends the goals
        return ["ros2", name, *flags, *extra, *[a for k, v in params.items() for a in ("-p", f"{k}:={v}")]]

    def close(self) -> None:
        self.node.close()


def _pose(x: float, y: float, yaw: float) -> M.Pose:
    return M.Pose(position=M.Point(x=x, y=y), orientation=M.Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
