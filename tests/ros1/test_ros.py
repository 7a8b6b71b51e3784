"""ROS 1: the node and the simulator bridge over a real roscore.

The ROS tests skip where ROS 1 is not installed, except when HYBRIDNAV_REQUIRE_ROS=1 (set by ``.ci/run``, which
installs it), where a missing ROS fails them: on CI they always run."""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time
from typing import Any

import numpy as np
import pytest
from ros1_helpers import _probe, _spawn, _stop, needs_ros

from extras_skip import require_extra


@needs_ros
def test_the_node_drives_the_simulated_robot_to_the_target_over_ros(
    roscore: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """The node drives the simulator (drifting odometry, noisy ranges) to the target; `ros record`'s bag of the
    session maps map2 (`slam build --bag`) closer to the truth than the odometry."""
    sim = _spawn(roscore, "ros", "sim", "--map", "map2", "--seed", "0", "--speed", "2", "--odometry-slip", "0.05",
                 "--lidar-noise", "0.01", log=tmp_path / "sim.log")  # fmt: skip
    nav = _spawn(
        roscore,
        "ros",
        "navigate",
        "_publish_on_scan:=true",
        f"_stats_file:={tmp_path / 'stats.json'}",
        log=tmp_path / "nav.log",
    )
    bag = tmp_path / "session.bag"
    rec = _spawn(roscore, "ros", "record", "--out", str(bag), log=tmp_path / "rec.log")
    rospy = _probe()
    import geometry_msgs.msg as gm
    import std_msgs.msg as stdm

    statuses: list[dict[str, Any]] = []
    cmds: list[tuple[float, float]] = []
    rospy.Subscriber("/hybridnav_sim/status", stdm.String, lambda m: statuses.append(json.loads(m.data)))
    rospy.Subscriber("/cmd_vel", gm.Twist, lambda m: cmds.append((m.linear.x, m.angular.z)))
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not (statuses and statuses[-1]["done"]):
            assert sim.poll() is None and nav.poll() is None, (tmp_path / "nav.log").read_text()[-2000:]
            time.sleep(0.5)
        assert statuses, (tmp_path / "sim.log").read_text()[-2000:]
        last = statuses[-1]
        assert last["done"] and last["success"] and not last["collision"], last
        assert len(cmds) > 20 and max(abs(v) for v, _ in cmds) <= 0.22 + 1e-9
    finally:
        _stop(nav, sim, rec)
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["latency"]["samples"] > 10 and stats["latency"]["median_ms"] > 0
    # the recorded session gives the same verdict as the simulator
    from hybridnav.ros1.record import metrics

    m = metrics(str(bag))
    assert m["success"] and m["sim"]["success"] and m["path_length_m"] > 0.5 and m["cmd_vel_messages"] > 20
    # SLAM from the recorded session: every scan's pose against the simulator's truth (its status messages, of
    # which some may be dropped under load)
    require_extra("slam", "gtsam")
    from hybridnav.explore.drive import score_session

    s = score_session(bag, tmp_path / "map")
    assert s["with_truth"] >= max(50, s["scans"] // 2), s
    assert s["ate_m"] < 0.05 and s["ate_m"] < s["ate_odometry_m"], s
    assert (tmp_path / "map" / "map.yaml").is_file()


@needs_ros
def test_ros_slam_maps_live_while_the_navigator_drives(roscore: dict[str, str], tmp_path: pathlib.Path) -> None:
    """`ros slam` beside the navigator driving the simulated robot (drifting odometry, noisy ranges) to the target:
    it broadcasts its map -> odom (in a frame of its own here, beside the simulator's exact one) and publishes a
    latched map; on shutdown it writes a map that matches the world."""
    require_extra("slam", "gtsam")
    import nav_msgs.msg as nm
    import std_msgs.msg as stdm
    import tf2_msgs.msg as tfm

    from hybridnav.explore.score import map_match
    from hybridnav.slam.output import GridMap
    from hybridnav.world.maps import load_ros_map
    from hybridnav.world.registry import load_map

    out = tmp_path / "live"
    slam = _spawn(roscore, "ros", "slam", "--out", str(out), "_map_topic:=/slam_map", "_map_frame:=slam_map",
                  "_map_update_interval:=1.0", log=tmp_path / "slam.log")  # fmt: skip
    # SLAM first, as on a robot: its kernels are ready (compiled on a fresh install) before the robot moves
    deadline = time.monotonic() + 120
    while "slam up" not in (tmp_path / "slam.log").read_text() and time.monotonic() < deadline:
        assert slam.poll() is None, (tmp_path / "slam.log").read_text()[-2000:]
        time.sleep(0.5)
    sim = _spawn(roscore, "ros", "sim", "--map", "map2", "--seed", "0", "--speed", "2", "--odometry-slip", "0.05",
                 "--lidar-noise", "0.01", log=tmp_path / "sim.log")  # fmt: skip
    nav = _spawn(roscore, "ros", "navigate", log=tmp_path / "nav.log")
    rospy = _probe()
    statuses: list[dict[str, Any]] = []
    maps: list[Any] = []
    tfs: list[Any] = []
    rospy.Subscriber("/hybridnav_sim/status", stdm.String, lambda m: statuses.append(json.loads(m.data)))
    rospy.Subscriber("/slam_map", nm.OccupancyGrid, maps.append)
    rospy.Subscriber(
        "/tf", tfm.TFMessage, lambda m: tfs.extend(t for t in m.transforms if t.header.frame_id == "slam_map")
    )
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not (statuses and statuses[-1]["done"]):
            assert sim.poll() is None and slam.poll() is None, (tmp_path / "slam.log").read_text()[-2000:]
            time.sleep(0.5)
        assert statuses and statuses[-1]["success"], statuses[-1:]
        time.sleep(1.5)
        assert maps and maps[-1].info.width > 20 and len(tfs) > 20, (tmp_path / "slam.log").read_text()[-2000:]
    finally:
        _stop(nav, slam, sim)
    assert slam.returncode == 0 and (out / "map.yaml").is_file(), (tmp_path / "slam.log").read_text()[-2000:]
    g = load_ros_map(out / "map.yaml")
    prob = np.where(g.data == 100, 1.0, np.where(g.data == 0, 0.0, np.nan))
    match = map_match(GridMap(prob, (g.origin[0], g.origin[1]), g.resolution), load_map("map2"), np.zeros(3))
    assert match["precise"] >= 0.9 and match["complete"] >= 0.6, match


@needs_ros
def test_the_node_localizes_itself_over_ros_and_broadcasts_map_to_odom(
    roscore: dict[str, str], tmp_path: pathlib.Path
) -> None:
    from hybridnav.envs.nav import NavEnv

    _, info = NavEnv(map="map2", lidar={"beams": 360}).reset(seed=0)  # where the simulated robot starts
    x, y, yaw = (float(v) for v in info["pose"])
    sim = _spawn(roscore, "ros", "sim", "--map", "map2", "--seed", "0", "--speed", "2", log=tmp_path / "sim.log")
    nav = _spawn(
        roscore,
        "ros",
        "navigate",
        "_method:=navigation",
        "_localization:=builtin",
        f"_initial_x:={x}",
        f"_initial_y:={y}",
        f"_initial_yaw:={yaw}",
        log=tmp_path / "nav.log",
    )
    rospy = _probe()
    import std_msgs.msg as stdm
    import tf2_msgs.msg as tfm

    statuses: list[dict[str, Any]] = []
    estimated: list[tuple[float, float]] = []

    def on_tf(msg: Any) -> None:
        for t in msg.transforms:
            tr = t.transform.translation
            if t.child_frame_id == "odom" and (tr.x, tr.y) != (0.0, 0.0):  # the simulator's own is the identity
                estimated.append((tr.x, tr.y))

    rospy.Subscriber("/hybridnav_sim/status", stdm.String, lambda m: statuses.append(json.loads(m.data)))
    rospy.Subscriber("/tf", tfm.TFMessage, on_tf)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not (statuses and statuses[-1]["done"]):
            assert sim.poll() is None and nav.poll() is None, (tmp_path / "nav.log").read_text()[-2000:]
            time.sleep(0.5)
        assert statuses and statuses[-1]["done"] and statuses[-1]["success"], statuses[-1:]
    finally:
        _stop(nav, sim)
    assert len(estimated) > 10
    # the simulator's odom frame is its map frame, so map -> odom is the filter's error plus the skew between a scan
    # and the odometry it is paired with (the sim runs at 2x; up to ~0.1 m on a loaded machine); a filter that lost
    # the robot is off by metres
    assert float(np.median([math.hypot(a, b) for a, b in estimated])) < 0.2


@needs_ros
def test_the_watchdog_stops_the_robot_and_malformed_messages_are_survived(
    roscore: dict[str, str], tmp_path: pathlib.Path
) -> None:
    nav = _spawn(roscore, "ros", "navigate", "_method:=navigation", "_world:=map2", log=tmp_path / "nav.log")
    rospy = _probe()
    import geometry_msgs.msg as gm
    import nav_msgs.msg as nm
    import sensor_msgs.msg as sm
    import std_msgs.msg as stdm

    cmds: list[tuple[float, float, float]] = []
    modes: list[str] = []
    rospy.Subscriber("/cmd_vel", gm.Twist, lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)))
    rospy.Subscriber("/hybridnav_navigator/mode", stdm.String, lambda m: modes.append(m.data))
    scan_pub = rospy.Publisher("/scan", sm.LaserScan, queue_size=1)
    odom_pub = rospy.Publisher("/odom", nm.Odometry, queue_size=1)
    goal_pub = rospy.Publisher("/move_base_simple/goal", gm.PoseStamped, queue_size=1, latch=True)
    img_pub = rospy.Publisher("/camera/image_raw", sm.Image, queue_size=1)

    def scan() -> Any:
        s = sm.LaserScan()
        s.angle_min, s.angle_increment, s.range_min, s.range_max = 0.0, math.radians(1.0), 0.12, 3.5
        s.angle_max = math.radians(359.0)
        s.ranges = [3.0] * 360
        return s

    def odom() -> Any:
        o = nm.Odometry()
        o.pose.pose.position.x, o.pose.pose.position.y = -1.5, -1.5
        o.pose.pose.orientation.w = 1.0
        return o

    g = gm.PoseStamped()
    g.pose.position.x, g.pose.position.y = 1.5, 1.5
    g.pose.orientation.w = 1.0
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not any(abs(v) > 1e-3 or abs(w) > 1e-3 for _, v, w in cmds[-3:]):
            goal_pub.publish(g)
            scan_pub.publish(scan())
            odom_pub.publish(odom())
            time.sleep(0.1)
        assert any(abs(v) > 1e-3 or abs(w) > 1e-3 for _, v, w in cmds[-3:]), (tmp_path / "nav.log").read_text()[-3000:]
        # malformed messages: a scan with a zero angle step, an image with a bad encoding, a NaN pose
        bad = scan()
        bad.angle_increment = 0.0
        scan_pub.publish(bad)
        img = sm.Image(height=2, width=2, encoding="yuv422", step=4, data=b"\0" * 8)
        img_pub.publish(img)
        nan_odom = odom()
        nan_odom.pose.pose.position.x = math.nan
        odom_pub.publish(nan_odom)
        # then no scan comes (the pose keeps coming): within the 0.5 s timeout + a tick, the commands are zero
        t_stop = time.monotonic()
        while time.monotonic() - t_stop < 1.5:
            odom_pub.publish(odom())
            time.sleep(0.1)
        late = [(v, w) for t, v, w in cmds if t > t_stop + 0.8]
        assert late and all(v == 0.0 and w == 0.0 for v, w in late)
        # the malformed scan stops the robot at once (not only when the watchdog finds the scans stale)
        assert any(m.startswith("stopped: bad scan") for m in modes), modes
        assert nav.poll() is None  # alive after the malformed messages
        assert "dropped a malformed" in (tmp_path / "nav.log").read_text()
        n = len(cmds)
        time.sleep(0.5)
        assert len(cmds) > n  # still publishing at its rate
    finally:
        _stop(nav)
    assert nav.returncode == 0


@needs_ros
def test_under_sim_time_the_node_survives_bursts_of_bad_input_and_stops_when_the_simulator_dies(
    roscore: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """A 1 kHz burst of inconsistent, oversized and all-NaN scans and NaN odometry: the commands stay within the
    robot's limits and the node keeps running; untrustworthy scans alone: zero commands; then /clock and every
    input stop (the simulator died): the node's timer runs on that clock and stops too, and the wall-clock
    watchdog still puts zero on /cmd_vel."""
    rospy = _probe()
    import geometry_msgs.msg as gm
    import nav_msgs.msg as nm
    import rosgraph_msgs.msg as rgm
    import sensor_msgs.msg as sm
    import std_msgs.msg as stdm

    rospy.set_param("/use_sim_time", True)
    nav = _spawn(roscore, "ros", "navigate", "_method:=navigation", "_world:=map2", log=tmp_path / "nav.log")
    cmds: list[tuple[float, float, float]] = []
    modes: list[str] = []
    rospy.Subscriber("/cmd_vel", gm.Twist, lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)))
    rospy.Subscriber("/hybridnav_navigator/mode", stdm.String, lambda m: modes.append(m.data))
    clock_pub = rospy.Publisher("/clock", rgm.Clock, queue_size=10)
    scan_pub = rospy.Publisher("/scan", sm.LaserScan, queue_size=100)
    odom_pub = rospy.Publisher("/odom", nm.Odometry, queue_size=100)
    goal_pub = rospy.Publisher("/move_base_simple/goal", gm.PoseStamped, queue_size=1, latch=True)
    sim = [1.0]

    def tick_clock(dt: float) -> None:
        sim[0] += dt
        clock_pub.publish(rgm.Clock(clock=rospy.Time.from_sec(sim[0])))

    def scan(n: int = 360, value: float = 3.0, span: float = 359.0) -> Any:
        s = sm.LaserScan()
        s.angle_min, s.angle_increment, s.range_min, s.range_max = 0.0, math.radians(span / (n - 1)), 0.12, 3.5
        s.angle_max = math.radians(span)
        s.ranges = [value] * n
        return s

    def odom(x: float = -1.5) -> Any:
        o = nm.Odometry()
        o.pose.pose.position.x, o.pose.pose.position.y = x, -1.5
        o.pose.pose.orientation.w = 1.0
        return o

    def moving(window: list[tuple[float, float, float]]) -> bool:
        return any(abs(v) > 1e-3 or abs(w) > 1e-3 for _, v, w in window)

    def drive_until_moving() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not moving(cmds[-3:]):
            tick_clock(0.1)
            goal_pub.publish(g)
            scan_pub.publish(scan())
            odom_pub.publish(odom())
            time.sleep(0.1)
        assert moving(cmds[-3:]), (tmp_path / "nav.log").read_text()[-3000:]

    g = gm.PoseStamped()
    g.pose.position.x, g.pose.position.y = 1.5, 1.5
    g.pose.orientation.w = 1.0
    try:
        drive_until_moving()
        bad = [scan(n=10, span=359.0), scan(n=5000, span=1.0), scan(value=math.nan), scan(value=math.inf)]
        bad[0].ranges = [3.0] * 5000  # 5000 ranges claimed over 10 beams' angles
        t_burst = time.monotonic()
        for i in range(1000):  # about 1 kHz for a second
            scan_pub.publish(bad[i % 4] if i % 5 else scan())
            odom_pub.publish(odom(math.nan) if i % 7 == 0 else odom())
            if i % 10 == 0:
                tick_clock(0.01)
            time.sleep(0.001)
        burst = [(v, w) for t, v, w in cmds if t >= t_burst]
        assert burst and all(abs(v) <= 0.22 + 1e-6 and abs(w) <= 2.84 + 1e-6 for v, w in burst)
        assert nav.poll() is None, (tmp_path / "nav.log").read_text()[-3000:]
        t_bad = time.monotonic()  # then only untrustworthy scans (and good odometry): zero, at once
        while time.monotonic() - t_bad < 1.0:
            tick_clock(0.02)
            scan_pub.publish(bad[int(10 * (time.monotonic() - t_bad)) % 3])
            odom_pub.publish(odom())
            time.sleep(0.02)
        stopped = [(v, w) for t, v, w in cmds if t > t_bad + 0.3]
        assert stopped and all(v == 0.0 and w == 0.0 for v, w in stopped)
        assert any(m.startswith("stopped: bad scan") for m in modes), modes
        drive_until_moving()  # good input again: it drives again
        t_stop = time.monotonic()  # now the simulator dies: no clock, no scan, no odometry
        time.sleep(1.6)
        late = [(v, w) for t, v, w in cmds if t > t_stop + 0.8]
        assert late and all(v == 0.0 and w == 0.0 for v, w in late), (late[-5:], modes[-5:])
        assert any(("wall clock" in m) or m == "watchdog: clock stopped" for m in modes), modes
        assert nav.poll() is None
    finally:
        _stop(nav)
        rospy.delete_param("/use_sim_time")
    assert nav.returncode == 0, (tmp_path / "nav.log").read_text()[-3000:]


def test_without_ros_the_commands_say_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import hybridnav.ros1 as ros
    from hybridnav.cli import main

    monkeypatch.setitem(sys.modules, "rospy", None)  # `import rospy` raises ImportError
    monkeypatch.setattr(ros, "_system_site_dirs", lambda: ())
    with pytest.raises(ros.RosUnavailableError, match="apt-get install ros-core python3-rospy"):
        ros.import_rospy()
    assert not ros.ros_available()
    assert main(["ros", "navigate"]) == 2
    assert "ROS 1 is not installed" in capsys.readouterr().err
    # ROS-style arguments are only accepted by the ros commands
    with pytest.raises(SystemExit):
        main(["maps", "_method:=hybrid"])
