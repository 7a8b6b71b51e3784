"""ROS 2 actions over plain DDS: the ``nav2_msgs/action/NavigateToPose`` server and client, laid out as rcl_action
lays an action out (no rclpy).

An action ``/navigate_to_pose`` is three services and two topics (rcl_action's names):

- ``/navigate_to_pose/_action/send_goal`` (``NavigateToPose_SendGoal``: goal id + goal -> accepted + stamp),
- ``/navigate_to_pose/_action/get_result`` (goal id -> status + result, answered once the goal is terminal),
- ``/navigate_to_pose/_action/cancel_goal`` (``action_msgs/srv/CancelGoal``),
- ``/navigate_to_pose/_action/feedback`` (``NavigateToPose_FeedbackMessage``, default QoS),
- ``/navigate_to_pose/_action/status`` (``action_msgs/msg/GoalStatusArray``, reliable + transient local, depth 1).

A service ``/s`` is the DDS topics ``rq/sRequest`` and ``rr/sReply`` (ROS 2's topic name mapping), with the
services' default QoS (reliable, volatile, keep last 10). The request header is rmw_cyclonedds_cpp's: the client's
64-bit id and a sequence number in front of the payload, copied into the reply (:class:`msgs.ServiceMessage`).
rmw_fastrtps_cpp carries the same header as RTPS sample identities instead, so a client on rmw_fastrtps_cpp does
not talk to this server (ROS 2 services do not cross rmw vendors); the topics (feedback, status, /goal_pose, /plan,
the costmap) work with any rmw.

Goal states follow action_msgs/GoalStatus: ACCEPTED 1, EXECUTING 2, CANCELING 3, SUCCEEDED 4, CANCELED 5,
ABORTED 6 (UNKNOWN 0 for a goal id the server does not know).
"""

from __future__ import annotations

import functools
import logging
import math
import threading
import time
import uuid as uuidlib
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hybridnav.ros2 import msgs as M
from hybridnav.ros2.transport import LATCHED, Ros2Node

log = logging.getLogger(__name__)

UNKNOWN, ACCEPTED, EXECUTING, CANCELING, SUCCEEDED, CANCELED, ABORTED = range(7)
TERMINAL = (SUCCEEDED, CANCELED, ABORTED)
STATUS_NAMES = {0: "unknown", 1: "accepted", 2: "executing", 3: "canceling", 4: "succeeded", 5: "canceled",
                6: "aborted"}  # fmt: skip
#: CancelGoal's return codes
CANCEL_NONE, CANCEL_REJECTED, CANCEL_UNKNOWN_GOAL, CANCEL_TERMINATED = range(4)
#: nav2_msgs NavigateToPose result error codes (Jazzy): NONE, UNKNOWN
ERROR_NONE, ERROR_UNKNOWN = 0, 9000


def service_topics(action: str, service: str) -> tuple[str, str]:
    """The DDS request and reply topics of ``action``'s ``service`` (send_goal, get_result, cancel_goal)."""
    base = action.strip("/")
    return f"rq/{base}/_action/{service}Request", f"rr/{base}/_action/{service}Reply"


def topic(action: str, name: str) -> str:
    """The ROS topic of ``action``'s feedback or status."""
    return "/" + action.strip("/") + "/_action/" + name


@dataclass
class Goal:
    """A goal the server accepted: its id (16 bytes), the request, its state and, once terminal, its result."""

    goal_id: bytes
    request: M.NavigateToPose_Goal
    stamp: M.Time
    accepted_s: float
    status: int = EXECUTING
    result: M.NavigateToPose_Result = field(default_factory=M.NavigateToPose_Result)
    #: get_result requests waiting for the goal to end: (client id, sequence number)
    waiting: list[tuple[int, int]] = field(default_factory=list)
    #: set at acceptance for a goal the owner will abort at once, with this reason (rcl answers SendGoal with
    #: accepted alone: an aborted result is how a client learns why)
    abort_reason: str = ""


class NavigateToPoseServer:
    """The server side of an action ``name`` of type NavigateToPose, on ``node``.

    ``on_goal(goal) -> str | None`` is called for a new goal (under the server's lock): it returns why the goal
    is rejected, or None to accept it; an accepted goal is EXECUTING at once and preempts the one before it, which
    is aborted with "preempted" (as Nav2's BT navigator does). ``on_cancel(goal)`` is called for a goal a client
    cancels (its state is CANCELING; the owner ends it with :meth:`finish`). Requests are answered on the DDS
    listener threads; a request that cannot be read is answered as rejected (or dropped when even its header is
    unreadable) and logged; the server goes on serving."""

    def __init__(
        self,
        node: Ros2Node,
        name: str = "/navigate_to_pose",
        on_goal: Callable[[Goal], str | None] | None = None,
        on_cancel: Callable[[Goal], None] | None = None,
        keep_results: int = 64,
    ) -> None:
        self.name, self.on_goal, self.on_cancel = name, on_goal, on_cancel
        self.keep_results = keep_results
        self.lock = threading.RLock()
        self.goals: OrderedDict[bytes, Goal] = OrderedDict()
        self.active: Goal | None = None
        self.rejected: list[str] = []
        self._warned: dict[str, float] = {}
        # every publisher before the first subscription: a client already waiting sends its request the moment the
        # server's reader appears, and its callback answers and publishes the status at once (a request that came
        # before the status publisher existed was dropped, and its client waited for a result that never came)
        send, result, cancel = (service_topics(name, s) for s in ("send_goal", "get_result", "cancel_goal"))
        self._send_reply = node.publisher(send[1], M.NavigateToPose_SendGoal_Response)
        self._result_reply = node.publisher(result[1], M.NavigateToPose_GetResult_Response)
        self._cancel_reply = node.publisher(cancel[1], M.CancelGoal_Response)
        self._feedback = node.publisher(topic(name, "feedback"), M.NavigateToPose_FeedbackMessage)
        self._status = node.publisher(topic(name, "status"), M.GoalStatusArray, LATCHED)
        self.publish_status()
        node.subscribe(send[0], M.NavigateToPose_SendGoal_Request, self._on_send_goal)
        node.subscribe(result[0], M.NavigateToPose_GetResult_Request, self._on_get_result)
        node.subscribe(cancel[0], M.CancelGoal_Request, self._on_cancel)

    def _warn(self, key: str, text: str) -> None:
        if time.monotonic() - self._warned.get(key, -1e9) > 2.0:
            self._warned[key] = time.monotonic()
            log.warning("hybridnav: %s %s", self.name, text)

    # ---- services
    def _on_send_goal(self, req: M.NavigateToPose_SendGoal_Request) -> None:
        bad = getattr(req, "malformed", "")
        gid = bytes(req.goal_id.uuid)
        why = f"unreadable goal request ({bad})" if bad else None
        with self.lock:
            if why is None and len(gid) != 16:
                why = f"goal id has {len(gid)} bytes, not 16"
            if why is None and gid in self.goals:
                why = "goal id already used"
            now = time.time()
            goal = Goal(gid, req.goal, M.stamp(now), now)
            if why is None and self.on_goal is not None:
                why = self.on_goal(goal)
            if why is None:
                if self.active is not None and self.active.status not in TERMINAL:
                    self._end(self.active, ABORTED, ERROR_UNKNOWN, "preempted by a new goal")
                self.goals[gid] = goal
                self.active = goal
                self._trim()
            else:
                self.rejected.append(why)
                self._warn("reject", f"rejected a goal: {why}")
            self._send_reply(M.NavigateToPose_SendGoal_Response(guid=req.guid, seq=req.seq, accepted=why is None,
                                                                stamp=goal.stamp))  # fmt: skip
            if why is None:
                self.publish_status()

    def _on_get_result(self, req: M.NavigateToPose_GetResult_Request) -> None:
        if getattr(req, "malformed", ""):
            self._warn("result", f"unreadable get_result request ({req.malformed})")  # type: ignore[attr-defined]
        with self.lock:
            goal = self.goals.get(bytes(req.goal_id.uuid))
            if goal is None:
                self._result_reply(M.NavigateToPose_GetResult_Response(guid=req.guid, seq=req.seq, status=UNKNOWN))
            elif goal.status in TERMINAL:
                self._reply_result(req.guid, req.seq, goal)
            else:
                goal.waiting.append((req.guid, req.seq))

    def _reply_result(self, guid: int, seq: int, goal: Goal) -> None:
        rep = M.NavigateToPose_GetResult_Response(guid=guid, seq=seq, status=goal.status, result=goal.result)
        self._result_reply(rep)

    def _on_cancel(self, req: M.CancelGoal_Request) -> None:
        """action_msgs/CancelGoal's rules: a zero id and zero stamp cancel every goal; a zero id and a stamp, every
        goal accepted at or before it; an id, that goal (and with a stamp, those at or before it too)."""
        bad = getattr(req, "malformed", "")
        with self.lock:
            if bad:
                self._warn("cancel", f"unreadable cancel request ({bad})")
                self._cancel_reply(M.CancelGoal_Response(guid=req.guid, seq=req.seq, return_code=CANCEL_REJECTED))
                return
            gid = bytes(req.goal_info.goal_id.uuid)
            t = M.seconds(req.goal_info.stamp)
            any_id = not any(gid)
            chosen = [g for g in self.goals.values()
                      if (not any_id and g.goal_id == gid) or (t > 0 and M.seconds(g.stamp) <= t)
                      or (any_id and t == 0)]  # fmt: skip
            live = [g for g in chosen if g.status not in TERMINAL]
            if not any_id and gid not in self.goals and not live:
                code = CANCEL_UNKNOWN_GOAL
            elif chosen and not live:
                code = CANCEL_TERMINATED
            else:
                code = CANCEL_NONE
            for g in live:
                g.status = CANCELING
            infos = [M.GoalInfo(M.UUID(list(g.goal_id)), g.stamp) for g in live]
            self._cancel_reply(
                M.CancelGoal_Response(guid=req.guid, seq=req.seq, return_code=code, goals_canceling=infos)
            )
            if live:
                self.publish_status()
            for g in live:
                if self.on_cancel is not None:
                    self.on_cancel(g)
                else:
                    self.finish(g, CANCELED)

    # ---- the owner's side
    def finish(self, goal: Goal, status: int, error_code: int = ERROR_NONE, error_msg: str = "") -> None:
        """End ``goal``: SUCCEEDED, CANCELED or ABORTED (with a Nav2 error code and message)."""
        with self.lock:
            if goal.status not in TERMINAL:
                self._end(goal, status, error_code, error_msg)
                self.publish_status()

    def _end(self, goal: Goal, status: int, error_code: int, error_msg: str) -> None:
        goal.status = status
        goal.result = M.NavigateToPose_Result(error_code=error_code, error_msg=error_msg)
        for guid, seq in goal.waiting:
            self._reply_result(guid, seq, goal)
        goal.waiting.clear()
        if goal is self.active:
            self.active = None
        log.info("hybridnav: goal %s %s%s", uuidlib.UUID(bytes=goal.goal_id), STATUS_NAMES[status],
                 f" ({error_msg})" if error_msg else "")  # fmt: skip

    def feedback(self, goal: Goal, fb: M.NavigateToPose_Feedback) -> None:
        self._feedback(M.NavigateToPose_FeedbackMessage(goal_id=M.UUID(list(goal.goal_id)), feedback=fb))

    def publish_status(self) -> None:
        with self.lock:
            status = [M.GoalStatus(M.GoalInfo(M.UUID(list(g.goal_id)), g.stamp), g.status) for g in self.goals.values()]
            self._status(M.GoalStatusArray(status_list=status))

    def _trim(self) -> None:
        while len(self.goals) > self.keep_results:
            old = next((k for k, g in self.goals.items() if g.status in TERMINAL), None)
            if old is None:
                break
            del self.goals[old]


@dataclass
class GoalOutcome:
    """What a client saw of one goal: accepted, the feedback it received, the final status and result."""

    accepted: bool
    status: int = UNKNOWN
    result: M.NavigateToPose_Result | None = None
    feedback: list[M.NavigateToPose_Feedback] = field(default_factory=list)

    @property
    def status_name(self) -> str:
        return STATUS_NAMES.get(self.status, str(self.status))


class NavigateToPoseClient:
    """A NavigateToPose action client on ``node`` (rmw_cyclonedds_cpp's service mapping, like the server)."""

    def __init__(self, node: Ros2Node, name: str = "/navigate_to_pose", stop: threading.Event | None = None) -> None:
        self.name = name
        #: set (e.g. by Ctrl-C): calls give up waiting
        self.stop = stop or threading.Event()
        self.id = uuidlib.uuid4().int & ((1 << 64) - 1)
        self._seq = 0
        self._cv = threading.Condition()
        self._replies: dict[tuple[str, int], Any] = {}
        self._status: dict[bytes, int] = {}
        self._feedback: dict[bytes, list[M.NavigateToPose_Feedback]] = {}
        self._on_feedback: Callable[[M.NavigateToPose_Feedback], None] | None = None
        self._pubs: dict[str, Callable[[Any], None]] = {}
        for service, req_cls, rep_cls in (
            ("send_goal", M.NavigateToPose_SendGoal_Request, M.NavigateToPose_SendGoal_Response),
            ("get_result", M.NavigateToPose_GetResult_Request, M.NavigateToPose_GetResult_Response),
            ("cancel_goal", M.CancelGoal_Request, M.CancelGoal_Response),
        ):
            rq, rr = service_topics(name, service)
            node.subscribe(rr, rep_cls, functools.partial(self._on_reply, service))
            self._pubs[service] = node.publisher(rq, req_cls)
        node.subscribe(topic(name, "feedback"), M.NavigateToPose_FeedbackMessage, self._on_feedback_msg)
        node.subscribe(topic(name, "status"), M.GoalStatusArray, self._on_status, LATCHED)

    def _on_reply(self, service: str, m: Any) -> None:
        if m.guid != self.id or getattr(m, "malformed", ""):
            return
        with self._cv:
            self._replies[(service, m.seq)] = m
            self._cv.notify_all()

    def _on_feedback_msg(self, m: M.NavigateToPose_FeedbackMessage) -> None:
        gid = bytes(m.goal_id.uuid)
        with self._cv:
            if gid in self._feedback:
                self._feedback[gid].append(m.feedback)
                if self._on_feedback is not None:
                    self._on_feedback(m.feedback)

    def _on_status(self, m: M.GoalStatusArray) -> None:
        with self._cv:
            for s in m.status_list:
                self._status[bytes(s.goal_info.goal_id.uuid)] = int(s.status)
            self._cv.notify_all()

    def call(self, service: str, request: Any, timeout_s: float, resend_s: float = 1.0) -> Any | None:
        """Send ``request`` (its header filled in here) and wait for the reply; sent again every ``resend_s``
        until the server answers (a request written before discovery matched the server is lost, as in rmw)."""
        with self._cv:
            self._seq += 1
            request.guid, request.seq = self.id, self._seq
            key = (service, self._seq)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self.stop.is_set():
            self._pubs[service](request)
            with self._cv:
                self._cv.wait_for(lambda: key in self._replies, timeout=min(resend_s, deadline - time.monotonic()))
                if key in self._replies:
                    return self._replies.pop(key)
        return None

    def send_goal(
        self, x: float, y: float, yaw: float = 0.0, frame: str = "map", timeout_s: float = 30.0
    ) -> tuple[bytes, bool]:
        """Send a goal pose (m, rad, in ``frame``); returns its id and whether the server accepted it. Raises
        TimeoutError when no server answers within ``timeout_s``."""
        gid = uuidlib.uuid4().bytes
        pose = M.PoseStamped(
            header=M.Header(stamp=M.stamp(time.time()), frame_id=frame),
            pose=M.Pose(position=M.Point(x=x, y=y), orientation=M.Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
        )
        with self._cv:
            self._feedback[gid] = []
        req = M.NavigateToPose_SendGoal_Request(goal_id=M.UUID(list(gid)), goal=M.NavigateToPose_Goal(pose=pose))
        rep = self.call("send_goal", req, timeout_s)
        if rep is None:
            raise TimeoutError(f"no NavigateToPose server answered on {self.name} within {timeout_s:.0f} s")
        return gid, bool(rep.accepted)

    def result(self, gid: bytes, timeout_s: float) -> tuple[int, M.NavigateToPose_Result] | None:
        """Wait for the goal's result (its final status and the Result), or None after ``timeout_s``."""
        rep = self.call("get_result", M.NavigateToPose_GetResult_Request(goal_id=M.UUID(list(gid))), timeout_s,
                        resend_s=timeout_s)  # fmt: skip
        return None if rep is None else (int(rep.status), rep.result)

    def cancel(self, gid: bytes, timeout_s: float = 10.0) -> int | None:
        """Cancel the goal; the CancelGoal return code, or None if the server did not answer."""
        req = M.CancelGoal_Request(goal_info=M.GoalInfo(goal_id=M.UUID(list(gid))))
        rep = self.call("cancel_goal", req, timeout_s)
        return None if rep is None else int(rep.return_code)

    def feedback(self, gid: bytes) -> list[M.NavigateToPose_Feedback]:
        with self._cv:
            return list(self._feedback.get(gid, []))

    def status(self, gid: bytes) -> int:
        with self._cv:
            return self._status.get(gid, UNKNOWN)

    def on_feedback(self, fn: Callable[[M.NavigateToPose_Feedback], None] | None) -> None:
        self._on_feedback = fn
