"""The ROS 1 navigator's move_base action over a real roscore, as a Nav1 user's SimpleActionClient sees it: a goal
in another frame is aborted with the reason, a reachable goal succeeds with feedback on the way, a canceled goal
ends preempted and the robot stops."""

from __future__ import annotations

import json
import math
import pathlib
import time
from typing import Any

import numpy as np
from ros1_helpers import _probe, _spawn, _stop, needs_ros


def _goal(mb: Any, rospy: Any, x: float, y: float, frame: str = "map") -> Any:
    g = mb.MoveBaseGoal()
    g.target_pose.header.frame_id = frame
    g.target_pose.header.stamp = rospy.Time.now()
    g.target_pose.pose.position.x, g.target_pose.pose.position.y = x, y
    g.target_pose.pose.orientation.w = 1.0
    return g


@needs_ros
def test_ros1_move_base_action_aborts_succeeds_and_cancels(roscore: dict[str, str], tmp_path: pathlib.Path) -> None:
    rospy = _probe()
    import actionlib
    import geometry_msgs.msg as gm
    import move_base_msgs.msg as mb
    import std_msgs.msg as stdm

    from hybridnav.node.soak import GoalSampler
    from hybridnav.world.registry import load_map

    status: list[dict[str, Any]] = []
    cmds: list[tuple[float, float, float]] = []
    rospy.Subscriber("/hybridnav_sim/status", stdm.String, lambda m: status.append(json.loads(m.data)))
    rospy.Subscriber("/cmd_vel", gm.Twist, lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)))
    sim = _spawn(roscore, "ros", "sim", "--map", "map2", "--seed", "0", "--continuous", "--wall-clock",
                 "_publish_goal:=false", log=tmp_path / "sim.log")  # fmt: skip
    nav = _spawn(roscore, "ros", "navigate", "_method:=navigation", "_reach_m:=0.3", log=tmp_path / "nav.log")
    try:
        client = actionlib.SimpleActionClient("move_base", mb.MoveBaseAction)
        assert client.wait_for_server(rospy.Duration(120)), (tmp_path / "nav.log").read_text()[-2000:]
        deadline = time.monotonic() + 30
        while not status and time.monotonic() < deadline:
            time.sleep(0.1)
        start = status[-1]["pose"]
        sampler = GoalSampler(load_map("map2"))
        target = status[-1]["goal"]
        gx, gy = sampler.sample(np.random.default_rng(3), (start[0], start[1]), [(target[0], target[1], 0.6)]) or (0, 0)

        # another frame: aborted at once, saying why
        client.send_goal(_goal(mb, rospy, gx, gy, frame="odom"))
        assert client.wait_for_result(rospy.Duration(10))
        assert client.get_state() == actionlib.GoalStatus.ABORTED
        assert "map frame" in client.get_goal_status_text(), client.get_goal_status_text()

        # a reachable point: succeeded, with feedback (the pose estimate) on the way
        feedback: list[Any] = []
        client.send_goal(_goal(mb, rospy, gx, gy), feedback_cb=feedback.append)
        assert client.wait_for_result(rospy.Duration(120)), (tmp_path / "nav.log").read_text()[-2000:]
        assert client.get_state() == actionlib.GoalStatus.SUCCEEDED, client.get_goal_status_text()
        x, y = status[-1]["pose"][:2]
        assert math.hypot(x - gx, y - gy) < 0.45
        assert len(feedback) >= 3 and feedback[-1].base_position.header.frame_id == "map"

        # canceled midway: preempted, and the robot is commanded zero from then on
        client.send_goal(_goal(mb, rospy, start[0], start[1]))
        time.sleep(3.0)
        client.cancel_goal()
        t_cancel = time.monotonic()
        assert client.wait_for_result(rospy.Duration(10))
        assert client.get_state() == actionlib.GoalStatus.PREEMPTED, client.get_goal_status_text()
        time.sleep(1.0)
        late = [(v, w) for t, v, w in cmds if t > t_cancel + 0.3]
        assert late and all(v == 0.0 and w == 0.0 for v, w in late), late[:5]
    finally:
        _stop(nav, sim)
