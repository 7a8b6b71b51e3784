"""ROS 1 live faults over a real roscore: the simulator and the navigator each killed with SIGKILL mid-goal and
started again; the other side stops the robot within its timeout and one period, and drives again after."""

from __future__ import annotations

import json
import pathlib
import signal
import time
from typing import Any

from ros1_helpers import _probe, _spawn, _stop, needs_ros

#: the navigator's watchdog and period, the simulator's command timeout and step (their defaults), and what the
#: observer adds (both ends of a measured interval are messages it receives, each a few ms late)
NAV_TIMEOUT_S, NAV_PERIOD_S, SIM_TIMEOUT_S, SIM_STEP_S, OBSERVED_S = 0.5, 0.1, 0.5, 0.1, 0.02


def _moving(v: float, w: float) -> bool:
    return abs(v) > 1e-3 or abs(w) > 1e-3


def _wait(cond: Any, timeout_s: float, why: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not cond():
        time.sleep(0.05)
    assert cond(), why


@needs_ros
def test_ros1_the_navigator_and_the_simulator_killed_mid_goal_leave_a_stopped_robot_and_come_back(
    roscore: dict[str, str], tmp_path: pathlib.Path
) -> None:
    rospy = _probe()
    import geometry_msgs.msg as gm
    import std_msgs.msg as stdm

    cmds: list[tuple[float, float, float]] = []  # (arrival, v, w) of /cmd_vel
    applied: list[tuple[float, float, float]] = []  # (arrival, v, w) the simulator applied, from its status
    scans: list[float] = []
    rospy.Subscriber("/cmd_vel", gm.Twist, lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)))
    rospy.Subscriber("/hybridnav_sim/status", stdm.String,
                     lambda m: applied.append((time.monotonic(), *json.loads(m.data)["cmd"])))  # fmt: skip
    import sensor_msgs.msg as sm

    rospy.Subscriber("/scan", sm.LaserScan, lambda m: scans.append(time.monotonic()))
    sim_args = ("ros", "sim", "--map", "map2", "--seed", "0", "--continuous", "--wall-clock")
    nav_args = ("ros", "navigate", "_method:=navigation", "_publish_on_scan:=true")
    sim = _spawn(roscore, *sim_args, log=tmp_path / "sim.log")
    nav = _spawn(roscore, *nav_args, log=tmp_path / "nav.log")
    try:
        _wait(lambda: any(_moving(v, w) for _, v, w in applied[-3:]), 120, (tmp_path / "nav.log").read_text()[-2000:])
        # the navigator dies: the simulator's own command timeout stops the robot
        nav.send_signal(signal.SIGKILL)
        nav.wait(10)
        t_kill = time.monotonic()
        time.sleep(SIM_TIMEOUT_S + SIM_STEP_S + 1.0)
        last_cmd = max(t for t, _, _ in cmds if t <= t_kill)
        after = [(t, v, w) for t, v, w in applied if t > t_kill]
        moving_after = [t for t, v, w in after if _moving(v, w)]
        stop_at = min(t for t, v, w in after if not _moving(v, w) and t > max(moving_after, default=0.0))
        assert stop_at - last_cmd <= SIM_TIMEOUT_S + SIM_STEP_S + OBSERVED_S, (stop_at - last_cmd, after[:10])
        # a new navigator takes the goal on
        nav = _spawn(roscore, *nav_args, log=tmp_path / "nav2.log")
        n = len(applied)
        _wait(lambda: any(_moving(v, w) for _, v, w in applied[n:]), 120, (tmp_path / "nav2.log").read_text()[-2000:])
        # the simulator dies: the navigator commands zero within its timeout and one period of the last scan
        sim.send_signal(signal.SIGKILL)
        sim.wait(10)
        t_kill = time.monotonic()
        time.sleep(NAV_TIMEOUT_S + NAV_PERIOD_S + 1.0)
        last_scan = max(t for t in scans if t <= t_kill)
        late = [(v, w) for t, v, w in cmds if t > last_scan + NAV_TIMEOUT_S + NAV_PERIOD_S + OBSERVED_S]
        assert late and not any(_moving(v, w) for v, w in late), late[-5:]
        assert nav.poll() is None
        # the simulator comes back: the navigator drives again
        sim = _spawn(roscore, *sim_args, log=tmp_path / "sim2.log")
        n = len(cmds)
        _wait(lambda: any(_moving(v, w) for _, v, w in cmds[n:]), 120, (tmp_path / "nav2.log").read_text()[-2000:])
    finally:
        _stop(nav, sim)
    assert nav.returncode == 0, (tmp_path / "nav2.log").read_text()[-2000:]  # it ran on through it all


@needs_ros
def test_ros1_a_second_navigator_on_the_same_topics_is_reported_by_both(
    roscore: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """Two navigators publishing on /cmd_vel (the master knows both): each says so, within a few seconds."""
    args = ("ros", "navigate", "_method:=navigation", "_world:=map2")
    a = _spawn(roscore, *args, log=tmp_path / "a.log")
    b = _spawn(roscore, *args, "__name:=hybridnav_navigator_b", log=tmp_path / "b.log")
    said = "other publisher(s) on /cmd_vel"
    try:
        _wait(lambda: all(said in (tmp_path / f).read_text() for f in ("a.log", "b.log")), 120,
              (tmp_path / "a.log").read_text()[-1500:] + (tmp_path / "b.log").read_text()[-1500:])  # fmt: skip
        assert a.poll() is None and b.poll() is None
    finally:
        _stop(a, b)
