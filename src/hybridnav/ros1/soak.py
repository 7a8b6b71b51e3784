"""``hybridnav soak --ros 1``: the mission's side of ROS 1 (:class:`Ros1Link`).

The soak starts a roscore of its own (:class:`~hybridnav.ros1.master.OwnMaster`: a free port of 127.0.0.1, so a soak
never meets another ROS graph), a rospy node with the subscriptions and publishers
:class:`~hybridnav.node.mission.Mission` needs, and an actionlib client of the navigator's move_base action
(:mod:`hybridnav.ros1.move_base`) that follows every goal it sent, so that a replaced goal's result is seen too. The
processes are ``ros sim`` / ``ros navigate`` / ``ros slam`` with private parameters (``_name:=value``); the simulator
sets ``/use_sim_time`` for the nodes started after it.
"""

from __future__ import annotations

import math
import pathlib
import time
from collections.abc import Callable
from typing import Any

from hybridnav.ros1 import RosUnavailableError, import_rospy

#: actionlib_msgs/GoalStatus codes -> the soak's names (PREEMPTED and RECALLED: canceled; LOST: the server went)
STATUS_NAMES = {2: "canceled", 3: "succeeded", 4: "aborted", 5: "rejected", 8: "canceled", 9: "lost"}


def require_ros1() -> None:
    """A one-line error when ROS 1, roscore or actionlib is missing."""
    import_rospy()
    try:
        import actionlib  # noqa: F401
        import move_base_msgs.msg  # noqa: F401
    except ImportError as e:
        raise RosUnavailableError(
            f"soak --ros 1 needs actionlib and move_base_msgs ({e}): `make ros-deps`, or on Debian / Ubuntu `sudo "
            "apt-get install python3-actionlib python3-move-base-msgs`"
        ) from e
    import shutil

    if shutil.which("roscore") is None:
        raise RosUnavailableError("soak --ros 1 needs roscore on PATH: `make ros-deps` (Debian's ros-core)")


class Ros1Link:
    """:class:`~hybridnav.node.mission.MissionLink` over a roscore of the soak's own (see the module docstring)."""

    ros = 1

    def __init__(self, out: pathlib.Path) -> None:
        self.rospy = rospy = import_rospy()
        from hybridnav.ros1.master import OwnMaster

        self.master = OwnMaster(out / "ros")
        rospy.init_node("hybridnav_soak", disable_signals=True)
        import actionlib
        import geometry_msgs.msg as gm
        import move_base_msgs.msg as mb

        self.gm, self.mb = gm, mb
        self.client = actionlib.ActionClient("move_base", mb.MoveBaseAction)
        self._teleport = rospy.Publisher("/hybridnav_sim/teleport", gm.PoseStamped, queue_size=1)
        self._initialpose = rospy.Publisher("/initialpose", gm.PoseWithCovarianceStamped, queue_size=1)

    def subscribe(self, topic: str, kind: str, callback: Callable[[Any], None], qos: str = "reliable") -> None:
        import geometry_msgs.msg as gm
        import nav_msgs.msg as nm
        import sensor_msgs.msg as sm
        import std_msgs.msg as stdm

        cls = {"String": stdm.String, "LaserScan": sm.LaserScan, "Odometry": nm.Odometry, "Twist": gm.Twist}[kind]
        self.rospy.Subscriber(topic, cls, callback, queue_size=50)  # latched topics arrive latched on ROS 1

    def _pose(self, msg: Any, x: float, y: float, yaw: float) -> None:
        """Fill a geometry_msgs/Pose in place."""
        msg.position.x, msg.position.y = float(x), float(y)
        msg.orientation.z, msg.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)

    def teleport(self, x: float, y: float, yaw: float) -> None:
        msg = self.gm.PoseStamped()
        msg.header.frame_id = "map"
        self._pose(msg.pose, x, y, yaw)
        self._teleport.publish(msg)

    def initial_pose(self, x: float, y: float, yaw: float, covariance: list[float]) -> None:
        msg = self.gm.PoseWithCovarianceStamped()
        msg.header.frame_id = "map"
        self._pose(msg.pose.pose, x, y, yaw)
        msg.pose.covariance = list(covariance)
        self._initialpose.publish(msg)

    def send_goal(self, x: float, y: float, timeout_s: float) -> tuple[Any, bool]:
        """Send a MoveBaseGoal; its actionlib goal handle and whether the server took it (TimeoutError: no server
        answered within ``timeout_s``)."""
        from actionlib import CommState

        if not self.client.wait_for_server(self.rospy.Duration(timeout_s)):
            raise TimeoutError(f"no move_base action server within {timeout_s:.0f} s")
        goal = self.mb.MoveBaseGoal()
        goal.target_pose.header.frame_id = "map"
        goal.target_pose.header.stamp = self.rospy.Time.now()
        self._pose(goal.target_pose.pose, x, y, 0.0)
        handle = self.client.send_goal(goal)
        deadline = time.monotonic() + timeout_s
        while handle.get_comm_state() == CommState.WAITING_FOR_GOAL_ACK:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the move_base server did not acknowledge a goal within {timeout_s:.0f} s")
            time.sleep(0.02)
        rejected = handle.get_comm_state() == CommState.DONE and handle.get_goal_status() == 5
        return handle, not rejected

    def result(self, handle: Any, timeout_s: float) -> tuple[str, str] | None:
        from actionlib import CommState

        deadline = time.monotonic() + timeout_s
        while handle.get_comm_state() != CommState.DONE:
            if time.monotonic() > deadline or self.rospy.is_shutdown():
                return None
            time.sleep(0.05)
        status = int(handle.get_goal_status())
        return STATUS_NAMES.get(status, str(status)), str(handle.get_goal_status_text())

    def cancel(self, handle: Any) -> None:
        handle.cancel()

    def command(self, what: str, params: dict[str, str], flags: list[str]) -> list[str]:
        name = {"sim": "sim", "navigator": "navigate", "slam": "slam"}[what]
        params = {k: v for k, v in params.items() if k != "use_sim_time"}  # ROS 1: the graph's /use_sim_time
        if what == "sim":
            params["publish_goal"] = "false"  # the mission sends the goals
        return ["ros", name, *flags, *[f"_{k}:={v}" for k, v in params.items()]]

    def close(self) -> None:
        self.rospy.signal_shutdown("the soak ended")
        self.master.close()
