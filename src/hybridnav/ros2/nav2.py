"""What a Nav2 user expects of ``hybridnav ros2 navigate``: goals from RViz2's "2D Goal Pose" (``/goal_pose``) and
the ``/navigate_to_pose`` action (nav2_msgs/action/NavigateToPose, :mod:`hybridnav.ros2.action`), the plan on
``/plan`` and the costmap on ``/global_costmap/costmap``.

Goals, from any source, replace the one before: a new action goal aborts the active one ("preempted by a new goal",
as Nav2's BT navigator), and so does a goal on a topic. An action goal

- is rejected (SendGoal answers accepted = false; the reason is logged) when its pose is not finite, or its id is
  unreadable or already used;
- is aborted with a reason (``error_code`` 9000 UNKNOWN, ``error_msg``) when it is in a frame other than the map's
  (hybridnav does not transform goals), when no map has arrived yet, or when the navigator finds it unreachable
  (off the map, no free point within 0.5 m);
- succeeds when the robot stops within ``reach_m`` of it by its own pose estimate (the goal's orientation is not
  driven to: hybridnav's goal is where the target object is);
- is canceled on request: the robot stops on the next tick, then the result is CANCELED.

Feedback, at ``feedback_hz``: ``current_pose`` (the pose estimate, map frame), ``navigation_time``,
``distance_remaining`` (along the A* path the map half follows, straight-line when it has none),
``estimated_time_remaining`` (that distance at the mean speed so far, at least a quarter of the top speed) and
``number_of_recoveries`` (the map half's recovery behaviours this goal).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from hybridnav.node.node import NavigatorNode
from hybridnav.node.params import Nav2Params
from hybridnav.ros2 import action as A
from hybridnav.ros2 import msgs as M
from hybridnav.types import Pose2D


def nav2_costmap_values(cost: np.ndarray) -> np.ndarray:
    """costmap_2d costs (uint8: 0 free .. 252, 253 inscribed, 254 lethal, 255 unknown) -> the int8 values Nav2's
    costmap publisher puts in an OccupancyGrid: 0, 1..98 (``1 + 97 (c - 1) / 251``), 99, 100, -1."""
    c = np.asarray(cost, dtype=np.int32)
    out = 1 + (97 * (c - 1)) // 251
    out = np.where(c == 0, 0, out)
    out = np.where(c == 253, 99, out)
    out = np.where(c == 254, 100, out)
    out = np.where(c == 255, -1, out)
    return out.astype(np.int8)


def distance_along(path: np.ndarray | None, x: float, y: float, goal: tuple[float, float]) -> float:
    """The distance (m) left from (x, y): to the nearest point of ``path`` (P, 2) and along it to its end, then
    to ``goal``; straight to ``goal`` without a path."""
    if path is None or len(path) < 2:
        return math.hypot(goal[0] - x, goal[1] - y)
    p = np.asarray(path, dtype=float)
    k = int(np.argmin(np.hypot(p[:, 0] - x, p[:, 1] - y)))
    rest = p[k:]
    along = float(np.sum(np.hypot(np.diff(rest[:, 0]), np.diff(rest[:, 1])))) if len(rest) > 1 else 0.0
    return math.hypot(p[k, 0] - x, p[k, 1] - y) + along + math.hypot(goal[0] - p[-1, 0], goal[1] - p[-1, 1])


def _duration(seconds: float) -> M.Duration:
    t = M.stamp(max(0.0, seconds))
    return M.Duration(sec=t.sec, nanosec=t.nanosec)


class Nav2Interface:
    """Nav2's interfaces around a :class:`~hybridnav.node.node.NavigatorNode` on ROS 2: the action server, the
    /goal_pose subscription, the plan and the costmap. :meth:`tick` runs after each of the node's ticks, on its
    thread; the action's requests arrive on DDS listener threads and only validate and queue."""

    def __init__(self, node: NavigatorNode, transport: Any) -> None:
        self.node, self.transport = node, transport
        self.params: Nav2Params = node.params  # type: ignore[assignment]
        self.server: A.NavigateToPoseServer | None = None
        self._applied: A.Goal | None = None
        self._topic_goal = False
        self._last_feedback = -1e9
        self._last_costmap = -1e9
        self._last_pose: Pose2D | None = None
        self._travelled = 0.0
        self._recoveries0 = 0
        p = self.params
        if p.action_name:
            # a canceled goal stays CANCELING until the next tick has cleared the navigator's goal (the robot stops)
            self.server = A.NavigateToPoseServer(transport.node, p.action_name, self._accept, lambda goal: None)
        self._costmap = (
            transport.node.publisher(p.costmap_topic, M.OccupancyGrid, "latched") if p.costmap_topic else None
        )

    def on_topic_goal(self) -> None:
        """A goal arrived on a topic: it replaces an action goal (on the next tick)."""
        self._topic_goal = True

    # ---- the action (listener threads)
    def _accept(self, goal: A.Goal) -> str | None:
        pos = goal.request.pose.pose.position
        if not all(math.isfinite(float(v)) for v in (pos.x, pos.y, pos.z)):
            return f"goal pose ({pos.x}, {pos.y}) is not finite"
        frame = goal.request.pose.header.frame_id.lstrip("/")
        if frame and frame != self.params.map_frame:
            goal.abort_reason = (
                f"goal in frame {frame!r}; hybridnav takes goals in the map frame {self.params.map_frame!r}"
            )
        elif self.node.core.world is None and not self.params.mapless:
            goal.abort_reason = "no map yet: publish /map (or set -p world:=...) before sending goals"
        return None

    # ---- the node's thread
    def tick(self) -> None:
        core, server = self.node.core, self.server
        now = time.monotonic()
        if self._costmap is not None and now - self._last_costmap >= 1.0 / self.params.costmap_hz:
            self._publish_costmap()
        if server is None:
            return
        with self.node.lock, server.lock:
            g = server.active
            if g is None or g.status in A.TERMINAL:
                self._topic_goal = False
                return
            if self._topic_goal:
                self._topic_goal = False
                if g is self._applied:
                    server.finish(g, A.ABORTED, A.ERROR_UNKNOWN, "preempted by a goal on a topic")
                    return
            if g is not self._applied:
                self._applied = g
                if g.abort_reason:
                    server.finish(g, A.ABORTED, A.ERROR_UNKNOWN, g.abort_reason)
                    return
                pos = g.request.pose.pose.position
                core.on_goal(float(pos.x), float(pos.y))
                self._last_pose, self._travelled = core.pose(), 0.0
                self._recoveries0 = self._recoveries()
                return
            if g.status == A.CANCELING:
                core.clear_goal()
                server.finish(g, A.CANCELED)
            elif core.mode == "reached":
                server.finish(g, A.SUCCEEDED)
            elif core.goal_error is not None:
                why = core.goal_error
                core.clear_goal()
                server.finish(g, A.ABORTED, A.ERROR_UNKNOWN, why)
            elif now - self._last_feedback >= 1.0 / self.params.feedback_hz:
                self._last_feedback = now
                server.feedback(g, self._feedback(g))

    def _recoveries(self) -> int:
        nav = getattr(self.node.core.nav, "classical", self.node.core.nav)
        return int(getattr(nav, "stats", {}).get("recoveries", 0))

    def _feedback(self, g: A.Goal) -> M.NavigateToPose_Feedback:
        core = self.node.core
        pose = core.pose() or Pose2D(0.0, 0.0, 0.0)
        if self._last_pose is not None:
            self._travelled += math.hypot(pose.x - self._last_pose.x, pose.y - self._last_pose.y)
        self._last_pose = pose
        elapsed = time.time() - g.accepted_s
        goal = core.goal or (pose.x, pose.y)
        left = distance_along(core.global_path(), pose.x, pose.y, goal)
        vmax = float(core.limits[1])
        speed = max(self._travelled / elapsed if elapsed > 0 else 0.0, 0.25 * vmax)
        header = M.Header(stamp=M.stamp(self.transport.now()), frame_id=self.params.map_frame)
        q = M.Quaternion(z=math.sin(pose.theta / 2), w=math.cos(pose.theta / 2))
        return M.NavigateToPose_Feedback(
            current_pose=M.PoseStamped(header=header, pose=M.Pose(position=M.Point(x=pose.x, y=pose.y), orientation=q)),
            navigation_time=_duration(elapsed),
            estimated_time_remaining=_duration(left / speed),
            number_of_recoveries=max(0, min(32767, self._recoveries() - self._recoveries0)),
            distance_remaining=left,
        )

    def _publish_costmap(self) -> None:
        nav = getattr(self.node.core.nav, "classical", self.node.core.nav)
        cm = getattr(nav, "costmap", None)
        if cm is None or self.node.core.world is None or self.node.core.goal is None:
            return
        self._last_costmap = time.monotonic()
        h, w = cm.shape
        stamp = M.stamp(self.transport.now())
        info = M.MapMetaData(map_load_time=stamp, resolution=float(cm.resolution), width=w, height=h,
                             origin=M.Pose(position=M.Point(x=cm.origin[0], y=cm.origin[1])))  # fmt: skip
        data = np.ascontiguousarray(nav2_costmap_values(cm.cost), dtype=np.int8).ravel()
        assert self._costmap is not None
        self._costmap(
            M.OccupancyGrid(header=M.Header(stamp=stamp, frame_id=self.params.map_frame), info=info, data=data)
        )
