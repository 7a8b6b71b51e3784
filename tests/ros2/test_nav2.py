"""Nav2's interfaces on `hybridnav ros2 navigate`: the NavigateToPose action (against an independent Fast DDS client,
against `hybridnav ros2 goto`, and in-process for the protocol's rules), /goal_pose, /plan and the costmap."""

from __future__ import annotations

import json
import math
import pathlib
import subprocess
import time
from typing import Any

import numpy as np
import pytest
from dds_helpers import build_fastdds_peer, spawn, stop, wait_up

from extras_skip import require_extra

require_extra("ros2", "cyclonedds")
from hybridnav.ros2 import action as A
from hybridnav.ros2 import msgs as M

#: map2, seed 0: where the simulator puts the target (ros2 sim's log says it too)
TARGET = (-0.3656, -1.9379)
NO_TOPIC_GOALS = ("-p", "goal_topic:=", "-p", "goal_pose_topic:=")


@pytest.fixture(scope="session")
def action_client(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """The C++ NavigateToPose client on Fast DDS (tests/peers/fastdds/action_client.cpp)."""
    return build_fastdds_peer(tmp_path_factory, "nav2_action.idl", "action_client.cpp")


def _robot(domain: dict[str, str], tmp_path: pathlib.Path, *nav_args: str) -> tuple[Any, Any]:
    sim = spawn(domain, tmp_path / "sim.log", "ros2", "sim", "--map", "map2", "--seed", "0", "--speed", "2")
    nav = spawn(domain, tmp_path / "nav.log", "ros2", "navigate", "-p", "use_sim_time:=true", *nav_args)
    return sim, nav


def _run_client(exe: pathlib.Path, domain: dict[str, str], *args: str) -> dict[str, Any]:
    r = subprocess.run([str(exe), *args], env=domain, capture_output=True, text=True, timeout=150)
    assert r.returncode == 0, (r.returncode, r.stdout[-1500:], r.stderr[-1500:])
    out: dict[str, Any] = {"feedback": []}
    for line in r.stdout.splitlines():
        kind, _, rest = line.partition(" ")
        if kind == "feedback":
            out["feedback"].append([float(v) for v in rest.split()])
        elif kind == "result":
            status, code, *msg = rest.split(" ")
            out["result"] = (int(status), int(code), " ".join(msg))
        elif kind in ("accepted", "status"):
            out[kind] = int(rest)
        elif kind == "cancel":
            out["cancel"] = tuple(int(v) for v in rest.split())
    return out


def test_a_fast_dds_action_client_cancels_reaches_and_is_told_why_a_goal_fails(
    action_client: pathlib.Path, domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """An action client on ROS 2's default middleware, from the action's IDL, drives `ros2 navigate` (goals from
    the action only) on `ros2 sim`: a goal canceled mid-way (the robot had moved; CANCELED); the target (feedback
    at a steady rate, the distance shrinking; SUCCEEDED, and the simulator counts the success); a goal outside
    map2's outer wall (ABORTED, the reason in error_msg); a goal in the odom frame (ABORTED, says why)."""
    from hybridnav.ros2.transport import LATCHED, Ros2Node

    sim, nav = _robot(domain, tmp_path, *NO_TOPIC_GOALS)
    probe = Ros2Node("probe")
    status: list[dict[str, Any]] = []
    probe.subscribe("/hybridnav_sim/status", M.String, lambda m: status.append(json.loads(m.data)), LATCHED)
    try:
        wait_up(tmp_path / "nav.log", status)
        canceled = _run_client(action_client, domain, "1.5", "1.5", "2.0", "60")
        at_cancel = status[-1]["pose"]
        time.sleep(1.5)  # a loaded machine may deliver the last commands and statuses late: judge after it settles
        stopped_at = status[-1]["pose"]
        time.sleep(1.5)
        after_cancel = status[-1]["pose"]
        reached = _run_client(action_client, domain, f"{TARGET[0]}", f"{TARGET[1]}", "0", "120")
        off_map = _run_client(action_client, domain, "3.5", "0.5", "0", "30")
        in_odom = _run_client(action_client, domain, "1.0", "1.0", "0", "30", "odom")
        assert nav.poll() is None and sim.poll() is None
    finally:
        stop(nav, sim)
        probe.close()
    log = (tmp_path / "nav.log").read_text()[-3000:]
    assert canceled["accepted"] == 1 and canceled["cancel"] == (A.CANCEL_NONE, 1), (canceled, log)
    assert canceled["result"][0] == A.CANCELED and canceled["status"] == A.CANCELED, canceled
    xy = np.array([f[2:] for f in canceled["feedback"]])
    assert len(xy) >= 5 and np.hypot(*(xy[-1] - xy[0])) > 0.05, xy  # it drove before the cancel
    # it stopped promptly (at full speed 1.5 s would be 0.33 m) and stayed stopped
    assert math.hypot(stopped_at[0] - at_cancel[0], stopped_at[1] - at_cancel[1]) < 0.2, (at_cancel, stopped_at)
    assert math.hypot(after_cancel[0] - stopped_at[0], after_cancel[1] - stopped_at[1]) < 0.03
    assert reached["result"][0] == A.SUCCEEDED and reached["status"] == A.SUCCEEDED, (reached, log)
    fb = np.array(reached["feedback"])
    assert len(fb) >= 5 and fb[-1, 1] < fb[0, 1] and fb[-1, 1] < 0.8, fb[:, 1]
    rate = (len(fb) - 1) / (fb[-1, 0] - fb[0, 0])
    assert 2.0 < rate < 7.5, rate  # feedback_hz 5, on the wall clock (a loaded 2-core machine delays some)
    assert math.hypot(fb[-1, 2] - TARGET[0], fb[-1, 3] - TARGET[1]) < 0.6
    assert off_map["result"][0] == A.ABORTED and "off the map" in off_map["result"][2], off_map
    assert off_map["result"][1] == A.ERROR_UNKNOWN
    assert in_odom["result"][0] == A.ABORTED and "frame 'odom'" in in_odom["result"][2], in_odom
    assert nav.returncode == 0
    assert status and status[-1]["success"] and not status[-1]["collision"], status[-1:]  # the simulator agrees


def test_ros2_goto_reaches_map2s_target_and_rviz_sees_the_plan_and_the_costmap(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """`hybridnav ros2 goto X Y` (a NavigateToPose goal) against `ros2 sim` + `ros2 navigate`: exits 0 once the
    robot is at map2's target, which the simulator confirms; a goto that runs out of time cancels its goal and
    exits 1; meanwhile /plan is the A* path (map frame, from the
    start towards the target) and /global_costmap/costmap is the costmap on Nav2's scale (100 on the walls)."""
    from hybridnav.ros2.transport import LATCHED, Ros2Node

    sim, nav = _robot(domain, tmp_path, *NO_TOPIC_GOALS)
    probe = Ros2Node("probe")
    plans: list[Any] = []
    costmaps: list[Any] = []
    status: list[dict[str, Any]] = []
    probe.subscribe("/plan", M.Path, plans.append, LATCHED)
    probe.subscribe("/global_costmap/costmap", M.OccupancyGrid, costmaps.append, LATCHED)
    probe.subscribe("/hybridnav_sim/status", M.String, lambda m: status.append(json.loads(m.data)), LATCHED)
    try:
        wait_up(tmp_path / "nav.log", status)
        r = subprocess.run(
            [*spawn_args(), "ros2", "goto", f"{TARGET[0]}", f"{TARGET[1]}", "--timeout-s", "120"],
            env=domain, capture_output=True, text=True, timeout=160,
        )  # fmt: skip
        time.sleep(0.5)
        # a goal that does not end in time is canceled on the way out (as Ctrl-C does), exit 1
        late = subprocess.run([*spawn_args(), "ros2", "goto", "1.5", "1.5", "--timeout-s", "2"],
                              env=domain, capture_output=True, text=True, timeout=60)  # fmt: skip
    finally:
        stop(nav, sim)
        probe.close()
    assert late.returncode == 1 and "canceling the goal" in late.stderr and "canceled" in late.stderr, late.stderr
    assert r.returncode == 0, (r.stderr[-2000:], (tmp_path / "nav.log").read_text()[-2000:])
    assert "accepted" in r.stderr and "succeeded" in r.stderr and "m to go" in r.stderr
    assert status and status[-1]["success"] and not status[-1]["collision"], status[-1:]
    assert plans and plans[0].header.frame_id == "map" and len(plans[0].poses) >= 3
    end = plans[0].poses[-1].pose.position
    assert math.hypot(end.x - TARGET[0], end.y - TARGET[1]) < 0.5
    assert costmaps, "no costmap"
    cm = costmaps[-1]
    grid = np.asarray(cm.data, dtype=np.int8).reshape(cm.info.height, cm.info.width)
    assert cm.header.frame_id == "map" and grid.min() >= -1 and grid.max() == 100
    j = int((2.425 - cm.info.origin.position.y) / cm.info.resolution)  # the top wall of map2, at y = 2.425 m
    assert (grid[j] == 100).mean() > 0.8 and (grid == 100).mean() < 0.3  # lethal: the walls and obstacles
    assert ((grid > 0) & (grid < 99)).mean() > 0.3  # inflated around them: Nav2's 1..98


def spawn_args() -> list[str]:
    import sys

    return [sys.executable, "-m", "hybridnav.cli"]


def test_malformed_goals_are_rejected_or_aborted_with_a_reason_and_the_node_serves_on(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """No map (no /map, no world): a NaN pose is rejected; a well-formed goal is aborted with "no map yet"; the
    node is still there for the next one, which a goal on /goal_pose preempts (ABORTED, "preempted")."""
    from hybridnav.ros2.transport import LATCHED, Ros2Node

    nav = spawn(domain, tmp_path / "nav.log", "ros2", "navigate", "-p", "method:=navigation")
    node = Ros2Node("client")
    try:
        client = A.NavigateToPoseClient(node)
        nan_goal, accepted = client.send_goal(float("nan"), 0.0, timeout_s=10.0)
        assert accepted is False
        gid, accepted = client.send_goal(1.0, 1.0, timeout_s=10.0)
        assert accepted
        status, result = client.result(gid, timeout_s=10.0) or (None, None)
        assert status == A.ABORTED and result is not None and "no map yet" in result.error_msg
        # the node serves on: a map arrives (as a map server latches it), a goal on it is executing
        pub = node.publisher("/map", M.OccupancyGrid, LATCHED)
        info = M.MapMetaData(resolution=0.05, width=80, height=80, origin=M.Pose(position=M.Point(x=-2.0, y=-2.0)))
        pub(M.OccupancyGrid(header=M.Header(frame_id="map"), info=info, data=[0] * 6400))
        time.sleep(1.0)
        gid, accepted = client.send_goal(1.0, 1.0, timeout_s=10.0)
        assert accepted
        goal_pose = node.publisher("/goal_pose", M.PoseStamped)  # volatile, as RViz2's 2D Goal Pose tool
        time.sleep(1.0)
        goal_pose(M.PoseStamped(header=M.Header(frame_id="map"), pose=M.Pose(position=M.Point(x=-1.0, y=1.0))))
        status, result = client.result(gid, timeout_s=10.0) or (None, None)
        assert status == A.ABORTED and result is not None and "preempted" in result.error_msg, (status, result)
        assert nav.poll() is None
    finally:
        node.close()
        stop(nav)
    assert nav.returncode == 0
    log = (tmp_path / "nav.log").read_text()
    assert "rejected a goal: goal pose (nan, 0.0) is not finite" in log


@pytest.fixture(scope="session")
def bad_goal(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """A Fast DDS peer that sends a SendGoal request with an 8-byte goal id (tests/peers/fastdds/bad_goal.cpp)."""
    return build_fastdds_peer(tmp_path_factory, "bad_goal.idl", "bad_goal.cpp")


def test_a_goal_request_of_another_layout_gets_no_acceptance_and_the_node_serves_on(
    bad_goal: pathlib.Path, action_client: pathlib.Path, domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """A SendGoal request whose goal id is 8 bytes long (another layout under the type's name, from Fast DDS):
    Cyclone DDS drops a sample that does not deserialize before the node sees it (it logs "deserialization ...
    failed"), so the client gets no reply, as from rmw's own servers; what does parse but leaves bytes over is
    answered as rejected (tests/ros2/test_ros2.py). Either way the node stays up and serves the next goal."""
    nav = spawn(domain, tmp_path / "nav.log", "ros2", "navigate", "-p", "method:=navigation", "-p", "world:=map2")
    try:
        wait_up(tmp_path / "nav.log")
        r = subprocess.run([str(bad_goal)], env=domain, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and r.stdout.strip() in ("no reply", "reply 0"), (r.stdout, r.stderr)
        after = _run_client(action_client, domain, "3.5", "0.5", "0", "30")
        assert after["accepted"] == 1 and after["result"][0] == A.ABORTED and "off the map" in after["result"][2]
        assert nav.poll() is None
    finally:
        stop(nav)
    assert nav.returncode == 0


def test_the_action_servers_rules_preempt_cancel_and_unknown_goals(domain: dict[str, str]) -> None:
    """In one process, two participants: a second goal aborts the first ("preempted"); a cancel with a zero id
    and stamp cancels every live goal; a cancel of a finished goal says so; a result request for an unknown id
    answers UNKNOWN; a goal the owner refuses is rejected; the status topic tells each goal's state."""
    from hybridnav.ros2.transport import Ros2Node

    srv_node, cli_node = Ros2Node("server"), Ros2Node("client")
    try:
        server = A.NavigateToPoseServer(
            srv_node, on_goal=lambda g: "too far" if g.request.pose.pose.position.x > 9 else None
        )
        client = A.NavigateToPoseClient(cli_node)
        a, ok_a = client.send_goal(1.0, 1.0, timeout_s=10.0)
        b, ok_b = client.send_goal(2.0, 2.0, timeout_s=10.0)
        assert ok_a and ok_b
        assert client.result(a, 5.0) == (A.ABORTED, M.NavigateToPose_Result(A.ERROR_UNKNOWN, "preempted by a new goal"))
        _, ok_c = client.send_goal(20.0, 2.0, timeout_s=10.0)
        assert not ok_c and server.rejected[-1] == "too far"
        assert client.cancel(bytes(16)) == A.CANCEL_NONE
        assert client.result(b, 5.0) == (A.CANCELED, M.NavigateToPose_Result())
        assert client.cancel(b) == A.CANCEL_TERMINATED
        assert client.cancel(bytes(range(16))) == A.CANCEL_UNKNOWN_GOAL
        unknown = client.result(bytes(range(16)), 5.0)
        assert unknown is not None and unknown[0] == A.UNKNOWN
        deadline = time.monotonic() + 5.0
        while (client.status(a), client.status(b)) != (A.ABORTED, A.CANCELED) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (client.status(a), client.status(b)) == (A.ABORTED, A.CANCELED)
    finally:
        cli_node.close()
        srv_node.close()


def test_nav2_costmap_values_and_the_distance_left() -> None:
    """costmap_2d -> OccupancyGrid as Nav2 translates it; the distance along a path from a point beside it."""
    from hybridnav.ros2.nav2 import distance_along, nav2_costmap_values

    v = nav2_costmap_values(np.array([0, 1, 128, 252, 253, 254, 255], dtype=np.uint8))
    assert v.tolist() == [0, 1, 1 + 97 * 127 // 251, 98, 99, 100, -1]
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert distance_along(path, 0.9, 0.1, (1.0, 1.2)) == pytest.approx(math.hypot(0.1, 0.1) + 1.0 + 0.2)
    assert distance_along(None, 0.0, 0.0, (3.0, 4.0)) == 5.0


def test_the_rviz2_config_shows_what_the_node_publishes_and_its_tools_send_what_it_takes() -> None:
    """docs/hybridnav.rviz: its displays' topics are the node's defaults (map, costmap, plan, scan), its tools
    publish the initial pose and the goal where the node listens, with QoS the node's endpoints match."""
    import yaml

    from hybridnav.node.params import Nav2Params

    rviz = yaml.safe_load((pathlib.Path(__file__).resolve().parents[2] / "docs" / "hybridnav.rviz").read_text())
    manager = rviz["Visualization Manager"]
    shown = {d["Topic"]["Value"]: d for d in manager["Displays"] if "Topic" in d}
    p = Nav2Params()
    for topic in (p.map_topic, p.costmap_topic, p.plan_topic, p.scan_topic):
        assert topic in shown, topic
    assert shown[p.costmap_topic]["Color Scheme"] == "costmap"
    assert shown[p.costmap_topic]["Topic"]["Durability Policy"] == "Transient Local"  # the node latches it
    tools = {t["Class"]: t for t in manager["Tools"]}
    assert tools["rviz_default_plugins/SetGoal"]["Topic"]["Value"] == p.goal_pose_topic
    assert tools["rviz_default_plugins/SetInitialPose"]["Topic"]["Value"] == "/initialpose"
    assert "nav2_rviz_plugins/GoalTool" in tools  # Nav2's goal tool: the NavigateToPose action
