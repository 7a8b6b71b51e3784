"""move_base's action on ROS 1, around the navigator node: what Nav1 users send goals to.

``~action_name`` (``move_base``; "" turns it off) is an actionlib server of move_base_msgs/MoveBaseAction, polled
on the node's thread after each tick (no execute thread): ``move_base/goal``, ``move_base/cancel``,
``move_base/status``, ``move_base/feedback`` and ``move_base/result``, as ``move_base`` serves them, so
``actionlib.SimpleActionClient("move_base", MoveBaseAction)``, ``rostopic pub /move_base/cancel`` and RViz work as
they do with it. A goal

- is aborted with a reason when it is not finite, in a frame other than the map's, or sent before a map;
- succeeds when the navigator reaches it (mode ``reached``, within ``~reach_m`` by its pose estimate);
- is aborted with the navigator's reason when it cannot be reached (off the map, no free point near it);
- is canceled ("preempted") on request, the robot stopping on that tick; a new goal replaces it (actionlib cancels
  the old one, saying so), and so does a goal on ``~goal_topic`` (the old one aborted, saying so).

Feedback (the robot's pose estimate, map frame) goes out at ``~feedback_hz``. Needs Debian's
``python3-actionlib`` and ``python3-move-base-msgs``; without them the node runs with the goal topic alone and says
so.
"""

from __future__ import annotations

import math
import time
from typing import Any

from hybridnav.node.node import NavigatorNode, Transport
from hybridnav.node.params import MoveBaseParams


class MoveBaseInterface:
    """The polled SimpleActionServer of :mod:`hybridnav.ros1.move_base` (see there): :meth:`tick` runs on the node's
    thread after each of its ticks; actionlib's own threads only queue goals and cancel requests."""

    def __init__(self, node: NavigatorNode, rospy: Any, params: MoveBaseParams) -> None:
        import actionlib
        import move_base_msgs.msg as mb

        self.node, self.rospy, self.params, self.mb = node, rospy, params, mb
        self.server = actionlib.SimpleActionServer(params.action_name, mb.MoveBaseAction, auto_start=False)
        self.server.start()
        self._topic_goal = False
        self._last_feedback = -1e9

    def on_topic_goal(self) -> None:
        """A goal arrived on the goal topic: it replaces the action's goal (on the next tick)."""
        self._topic_goal = True

    def _refusal(self, goal: Any) -> str | None:
        """Why a goal cannot be taken, or None."""
        pos = goal.target_pose.pose.position
        if not all(math.isfinite(float(v)) for v in (pos.x, pos.y, pos.z)):
            return f"goal pose ({pos.x}, {pos.y}) is not finite"
        frame = str(goal.target_pose.header.frame_id).lstrip("/")
        if frame and frame != self.params.map_frame:
            return f"goal in frame {frame!r}; hybridnav takes goals in the map frame {self.params.map_frame!r}"
        if self.node.core.world is None and not self.params.mapless:
            return "no map yet: publish /map (or set _world:=...) before sending goals"
        return None

    def tick(self) -> None:
        s, core = self.server, self.node.core
        with self.node.lock:
            if s.is_new_goal_available():
                goal = s.accept_new_goal()  # a goal under way is canceled by actionlib, which says why
                if goal is None:
                    return
                self._topic_goal = False
                why = self._refusal(goal)
                if why is not None:
                    core.clear_goal()
                    s.set_aborted(text=why)
                    return
                pos = goal.target_pose.pose.position
                core.on_goal(float(pos.x), float(pos.y))
                self.rospy.loginfo(f"hybridnav: move_base goal ({pos.x:.2f}, {pos.y:.2f})")
                return
            if not s.is_active():
                self._topic_goal = False
                return
            if self._topic_goal:
                self._topic_goal = False
                s.set_aborted(text="preempted by a goal on a topic")
            elif s.is_preempt_requested():
                core.clear_goal()
                s.set_preempted(text="canceled on request")
            elif core.mode == "reached":
                s.set_succeeded(text="reached")
            elif core.goal_error is not None:
                why = core.goal_error
                core.clear_goal()
                s.set_aborted(text=why)
            elif time.monotonic() - self._last_feedback >= 1.0 / self.params.feedback_hz:
                self._last_feedback = time.monotonic()
                self._feedback()

    def _feedback(self) -> None:
        pose = self.node.core.pose()
        if pose is None:
            return
        fb = self.mb.MoveBaseFeedback()
        fb.base_position.header.frame_id = self.params.map_frame
        fb.base_position.header.stamp = self.rospy.Time.now()
        fb.base_position.pose.position.x, fb.base_position.pose.position.y = float(pose.x), float(pose.y)
        fb.base_position.pose.orientation.z = math.sin(pose.theta / 2)
        fb.base_position.pose.orientation.w = math.cos(pose.theta / 2)
        self.server.publish_feedback(fb)


class MoveBaseNavigatorNode(NavigatorNode):
    """The navigator node with move_base's action (:class:`MoveBaseInterface`) when actionlib is installed."""

    def __init__(self, params: MoveBaseParams, transport: Transport, rospy: Any) -> None:
        super().__init__(params, transport)
        self.move_base: MoveBaseInterface | None = None
        if params.action_name:
            try:
                self.move_base = MoveBaseInterface(self, rospy, params)
            except ImportError as e:
                transport.warn(
                    f"hybridnav: no {params.action_name} action ({e}): install python3-actionlib and "
                    "python3-move-base-msgs; goals on the goal topic only"
                )

    def on_goal(self, msg: Any) -> None:
        before = self.core.goal
        super().on_goal(msg)
        if self.move_base is not None and self.core.goal != before:
            self.move_base.on_topic_goal()

    def tick(self, timer: bool = True) -> None:
        super().tick(timer)
        if self.move_base is not None:
            self.move_base.tick()
