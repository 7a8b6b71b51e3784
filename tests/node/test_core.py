"""The navigator node's core without ROS: message conversion, builtin localization, the watchdog, the scan checks."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace as Msg

import numpy as np
import pytest

from hybridnav.geometry import quaternion_from_yaw
from hybridnav.node import convert


def _quat(yaw: float) -> Msg:
    x, y, z, w = quaternion_from_yaw(yaw)
    return Msg(x=x, y=y, z=z, w=w)


def test_scan_image_pose_and_grid_conversions() -> None:
    msg = Msg(
        angle_min=-math.pi,
        angle_increment=math.pi / 2,
        range_min=0.1,
        range_max=3.5,
        ranges=[1.0, math.inf, math.nan, 0.05],
    )
    s = convert.scan_from_msg(msg)
    assert s.angles.tolist() == pytest.approx([-math.pi, -math.pi / 2, 0.0, math.pi / 2])
    assert s.valid().tolist() == [True, False, False, False]  # inf: no return; NaN and below range_min: invalid
    for bad in (dict(angle_increment=0.0), dict(ranges=[]), dict(range_min=4.0), dict(angle_min=math.nan)):
        with pytest.raises(convert.MessageError):
            convert.scan_from_msg(Msg(**{**vars(msg), **bad}))
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), dtype=np.uint8)  # rows padded to a 12-byte step
    padded[:, :9] = rgb.reshape(2, 9)
    img = convert.image_from_msg(Msg(encoding="rgb8", height=2, width=3, step=12, data=padded.tobytes()))
    assert (img == rgb).all()
    bgr = convert.image_from_msg(Msg(encoding="bgr8", height=2, width=3, step=9, data=rgb[..., ::-1].tobytes()))
    assert (bgr == rgb).all()
    mono = convert.image_from_msg(Msg(encoding="mono8", height=1, width=2, step=2, data=bytes([7, 9])))
    assert mono.shape == (1, 2, 3) and mono[0, 1].tolist() == [9, 9, 9]
    with pytest.raises(convert.MessageError, match="not supported"):
        convert.image_from_msg(Msg(encoding="yuv422", height=1, width=1, step=2, data=b"ab"))
    with pytest.raises(convert.MessageError, match="data bytes"):
        convert.image_from_msg(Msg(encoding="rgb8", height=2, width=3, step=9, data=b"short"))
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        assert convert.yaw_from_quaternion(_quat(yaw)) == pytest.approx(yaw)
    with pytest.raises(convert.MessageError):
        convert.yaw_from_quaternion(Msg(x=0.0, y=0.0, z=0.0, w=0.0))
    occ = np.zeros((3, 4), dtype=bool)
    occ[0, 1] = True  # bottom row, second column
    unknown = np.zeros_like(occ)
    unknown[2, 3] = True
    info = Msg(
        height=3, width=4, resolution=0.5, origin=Msg(position=Msg(x=-1.0, y=2.0, z=0.0), orientation=_quat(0.0))
    )
    g = convert.grid_from_msg(Msg(info=info, data=convert.grid_to_msg_fields(occ, unknown)))
    assert g.data[0, 1] == 100 and g.data[2, 3] == -1 and g.data[1, 1] == 0 and g.origin == pytest.approx((-1, 2, 0))
    with pytest.raises(convert.MessageError, match="holds 11 cells"):
        convert.grid_from_msg(Msg(info=info, data=[0] * 11))


def test_builtin_localization_finds_map_to_odom_while_the_node_drives_the_robot() -> None:
    from hybridnav.closed_loop import observation
    from hybridnav.envs.nav import NavEnv
    from hybridnav.geometry import compose, inverse
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import Pose2D, Twist

    env = NavEnv(map="map2", lidar={"beams": 360})
    _, info = env.reset(seed=4)
    start = Pose2D.from_array(info["pose"])
    truth = np.array([0.3, -0.2, 0.1])  # map -> odom: where the robot's odometry frame lies in the map
    params = NodeParams(method="navigation", world="map2", localization="builtin")
    core = NavigatorCore(replace(params, initial_x=start.x, initial_y=start.y, initial_yaw=start.theta))
    core.on_goal(float(info["goal"][0]), float(info["goal"][1]))
    core.on_map_to_odom(Pose2D(5.0, 5.0, 0.0))  # an external transform is ignored
    errors = []
    for k in range(300):
        t = 0.1 * k
        o = observation(env, info)
        odom = Pose2D.from_array(compose(inverse(truth), o.pose.as_array()))
        core.on_odom(odom, o.velocity, t)
        core.on_scan(o.scan, t)
        cmd = core.step(t)
        est = core.pose()
        assert est is not None
        errors.append(math.hypot(est.x - o.pose.x, est.y - o.pose.y))
        _, _, term, trunc, info = env.step(env.config.robot.to_action(Twist(cmd.v, cmd.w)))
        if term or trunc:
            break
    assert info["success"], info
    assert core.localizer is not None and core.localizer.updates > 5
    m = core.map_to_odom
    assert math.hypot(m.x - truth[0], m.y - truth[1]) < 0.1 and abs(m.theta - truth[2]) < 0.1
    assert np.median(errors) < 0.08
    with pytest.raises(ValueError, match="localization"):
        NavigatorCore(NodeParams(method="navigation", world="map2", localization="amcl"))


def test_an_initial_pose_starts_the_filter_with_the_spread_of_its_covariance() -> None:
    """/initialpose's covariance sets the particles' spread, as AMCL reads it; a zero or broken one: the defaults."""
    from hybridnav.closed_loop import observation
    from hybridnav.envs.nav import NavEnv
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import Pose2D, Twist

    cov = [0.0] * 36
    cov[0], cov[7], cov[35] = 0.04**2, 0.03**2, 0.01**2
    assert convert.pose_spread_from_msg(Msg(covariance=cov)) == pytest.approx((0.04, 0.01))
    for bad in ([0.0] * 36, [math.nan] * 36, [-1.0] * 36, [0.1] * 35):
        assert convert.pose_spread_from_msg(Msg(covariance=bad)) is None
    env = NavEnv(map="map2", lidar={"beams": 360})
    _, info = env.reset(seed=4)
    pose = Pose2D.from_array(info["pose"])
    spreads = []
    for spread in ((0.04, 0.01), None):
        core = NavigatorCore(NodeParams(method="navigation", world="map2", localization="builtin"))
        core.on_initial_pose(pose, spread)
        o = observation(env, info)
        core.on_odom(o.pose, Twist(0.0, 0.0), 0.0)
        core.on_scan(o.scan, 0.0)
        core.localize()
        assert core.localizer is not None
        spreads.append(np.std(core.localizer.particles, axis=0))
    tight, default = spreads
    assert tight[:2] == pytest.approx([0.04, 0.04], rel=0.3) and tight[2] == pytest.approx(0.01, rel=0.3)
    assert default[:2] == pytest.approx([0.25, 0.25], rel=0.3) and default[2] == pytest.approx(0.2, rel=0.3)
    with pytest.raises(convert.MessageError, match="not finite"):
        core.on_initial_pose(Pose2D(math.nan, 0.0, 0.0), None)


def test_the_node_core_stops_on_stale_data_and_at_the_goal() -> None:
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import LaserScan, Pose2D, Twist

    core = NavigatorCore(NodeParams(method="navigation", world="map2", timeout_s=0.5))
    scan = LaserScan(np.full(360, 3.0), np.radians(np.arange(360.0)), 0.12, 3.5)
    assert core.step(0.0) == Twist(0.0, 0.0) and core.mode == "idle: no goal"
    core.on_goal(1.5, 1.5)
    core.on_scan(scan, 0.0)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.0)
    cmd = core.step(0.1)
    assert core.mode.startswith("navigate") or core.mode.startswith("recovery")
    assert math.isfinite(cmd.v) and abs(cmd.v) <= 0.22 + 1e-9 and abs(cmd.w) <= 2.5 + 1e-9
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.9)
    assert core.step(0.9) == Twist(0.0, 0.0) and core.mode == "watchdog: scan stale"
    core.on_scan(scan, 1.0)
    assert core.step(1.45) == Twist(0.0, 0.0) and core.mode == "watchdog: pose stale"
    core.on_odom(Pose2D(1.4, 1.5, 0.0), Twist(0.0, 0.0), 1.7)  # 4 m in 0.8 s: a jump, said; the robot stops
    core.on_scan(scan, 1.7)
    assert core.step(1.75) == Twist(0.0, 0.0) and core.mode == "stopped: odometry jumped"
    assert core.notices[-1][0] == "odom-jump" and "odometry jumped 4.17 m" in core.notices[-1][1]
    core.on_odom(Pose2D(1.4, 1.5, 0.0), Twist(0.0, 0.0), 1.78)  # it follows on
    assert core.step(1.8) == Twist(0.0, 0.0) and core.mode == "reached"
    # a new goal is not reached before the next step has looked at it (the action would succeed at once)
    core.on_goal(-1.0, 1.0)
    assert core.mode == "goal received"
    core.on_goal(1.5, 1.5)
    assert core.step(1.85) == Twist(0.0, 0.0) and core.mode == "reached"
    # a map -> odom correction moves the pose the node plans from
    core.on_map_to_odom(Pose2D(1.0, 0.0, math.pi / 2))
    p = core.pose()
    assert p is not None and (p.x, p.y) == pytest.approx((1.0 - 1.5, 1.4))
    with pytest.raises(convert.MessageError):
        core.on_goal(math.nan, 0.0)


def test_a_scan_that_cannot_be_trusted_stops_the_robot_until_a_good_one_comes() -> None:
    """10 ranges claimed over 360 degrees, 5000 over 360 degrees, all NaN: errors, and the core commands zero."""
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import LaserScan, Pose2D, Twist

    inc = 2 * math.pi / 360
    good = Msg(
        angle_min=0.0, angle_max=359 * inc, angle_increment=inc, range_min=0.12, range_max=3.5, ranges=[3.0] * 360
    )
    assert convert.scan_from_msg(good).ranges.size == 360
    # a driver that counts the end twice (angle_max = angle_min + N * increment) is accepted
    assert convert.scan_from_msg(Msg(**{**vars(good), "angle_max": 360 * inc})).ranges.size == 360
    for bad, what in (
        (dict(ranges=[3.0] * 10), "has 10 ranges"),
        (dict(ranges=[3.0] * 5000), "has 5000 ranges"),
        (dict(ranges=[math.nan] * 360), "no valid range"),
        (dict(ranges=[0.01] * 360), "no valid range"),
        (dict(angle_max=math.inf), "misconfigured"),
    ):
        with pytest.raises(convert.MessageError, match=what):
            convert.scan_from_msg(Msg(**{**vars(good), **bad}))
    core = NavigatorCore(NodeParams(method="navigation", world="map2", timeout_s=0.5))
    scan = LaserScan(np.full(360, 3.0), np.radians(np.arange(360.0)), 0.12, 3.5)
    core.on_goal(1.5, 1.5)
    core.on_scan(scan, 0.0)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.0)
    assert core.step(0.05) != Twist(0.0, 0.0) or core.mode.startswith(("navigate", "recovery"))
    core.reject_scan("LaserScan has 10 ranges")
    assert core.step(0.1) == Twist(0.0, 0.0) and core.mode.startswith("stopped: bad scan")
    core.on_scan(scan, 0.15)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.15)
    core.step(0.2)
    assert not core.mode.startswith("stopped")
    # consistent but implausible: 5000 ranges over one degree (blind to the sides), 30 000 ranges over 360 degrees
    for n, span, what in ((5000, 1.0, "covers 1.0 deg"), (30_000, 360.0, "more than ~max_scan_ranges")):
        narrow = LaserScan(np.full(n, 3.0), np.radians(np.linspace(0.0, span, n, endpoint=False)), 0.12, 3.5)
        with pytest.raises(convert.MessageError, match=what):
            core.on_scan(narrow, 0.25)
        assert core.step(0.3) == Twist(0.0, 0.0) and core.mode.startswith("stopped: bad scan")


def test_the_wall_clock_watchdog_stops_the_robot_when_the_inputs_or_the_clock_stop() -> None:
    """With use_sim_time the node's clock is the simulator's: when it stops, so does the node-time watchdog; the
    wall-clock one (time.perf_counter) still says stop."""
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import LaserScan, Pose2D, Twist

    core = NavigatorCore(NodeParams(method="navigation", world="map2", timeout_s=0.5))
    scan = LaserScan(np.full(360, 3.0), np.radians(np.arange(360.0)), 0.12, 3.5)
    core.on_goal(1.5, 1.5)
    core.on_scan(scan, 5.0, wall=100.0)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 5.0, wall=100.0)
    core.step(5.0, wall=100.05)
    assert core.mode.startswith(("navigate", "recovery"))
    # the simulator died: its clock stays at 5.1 s and nothing more arrives, while wall time goes on
    core.on_scan(scan, 5.1, wall=100.1)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 5.1, wall=100.1)
    assert core.step(5.1, wall=100.2) != Twist(0.0, 0.0) or core.mode.startswith(("navigate", "recovery"))
    assert core.wall_stale(5.1, 100.5) is None  # within the 0.5 s timeout
    assert core.step(5.1, wall=100.7) == Twist(0.0, 0.0) and core.mode == "watchdog: scan stopped (wall clock)"
    # scans keep coming (a bridge that relays a stale simulation) but the clock does not move: stop as well
    core.on_scan(scan, 5.1, wall=100.8)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 5.1, wall=100.8)
    assert core.step(5.1, wall=100.85) == Twist(0.0, 0.0) and core.mode == "watchdog: clock stopped"
    # the clock moves again: driving resumes
    core.on_scan(scan, 5.2, wall=100.9)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 5.2, wall=100.9)
    core.step(5.2, wall=100.95)
    assert core.mode.startswith(("navigate", "recovery"))


# ------------------------------------------------------------------------------------------------ over ROS


def test_a_mapless_node_drives_to_a_goal_in_the_odom_frame_from_its_scans_alone() -> None:
    """No /map, no ~world: the node plans on a blank map around itself and the goal, and the LiDAR shows it the
    walls of map2 as it drives; a /map that arrives is not used."""
    from hybridnav.closed_loop import observation
    from hybridnav.envs.nav import NavEnv
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import Twist
    from hybridnav.world.maps import WorldMap

    env = NavEnv(map="map2", lidar={"beams": 360})
    _, info = env.reset(seed=3)
    core = NavigatorCore(NodeParams(method="navigation", mapless=True))
    core.on_goal(float(info["goal"][0]), float(info["goal"][1]))
    assert core.step(0.0) == Twist(0.0, 0.0) and core.mode == "idle: mapless, waiting for odometry"
    core.on_map(WorldMap("elsewhere", (50.0, 50.0, 60.0, 60.0)))
    for k in range(400):
        t = 0.1 * k
        o = observation(env, info)
        core.on_odom(o.pose, o.velocity, t)  # the odom frame is the simulator's here
        core.on_scan(o.scan, t)
        cmd = core.step(t)
        _, _, term, trunc, info = env.step(env.config.robot.to_action(Twist(cmd.v, cmd.w)))
        if term or trunc:
            break
    assert info["success"], info
    assert core.world is not None and core.world.name == "mapless" and not core.world.boxes
    assert core.nav.costmap.obstacle.any()  # what it planned around, it saw


def test_inputs_out_of_order_a_looped_bag_and_a_clock_that_jumps_back_stop_the_robot_and_are_said() -> None:
    """A scan stamped before the last one is dropped and stops the robot until a good one; a stamp 10 s back is a
    new time line (taken, said); odometry out of order is dropped; the node's clock going back drops what came on
    the old time line (zero until fresh inputs), and says so."""
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import LaserScan, Pose2D, Twist

    core = NavigatorCore(NodeParams(method="navigation", world="map2", timeout_s=0.5))
    scan = LaserScan(np.full(360, 3.0), np.radians(np.arange(360.0)), 0.12, 3.5)
    core.on_goal(1.5, 1.5)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.0, stamp=100.0)
    core.on_scan(scan, 0.0, stamp=100.0)
    core.step(0.05)
    assert core.mode.startswith(("navigate", "recovery"))
    with pytest.raises(convert.MessageError, match="out of order"):
        core.on_scan(scan, 0.1, stamp=99.95)
    assert core.step(0.1) == Twist(0.0, 0.0) and core.mode.startswith("stopped: bad scan (LaserScan out of order")
    core.on_scan(scan, 0.15, stamp=100.1)
    core.step(0.15)
    assert core.mode.startswith(("navigate", "recovery"))
    with pytest.raises(convert.MessageError, match="Odometry out of order"):
        core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.2, stamp=99.9)
    core.on_scan(scan, 0.2, stamp=90.0)  # a bag looped: a new time line, taken
    assert core.bad_scan is None and core.notices[-1][0] == "scan-time"
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.2, stamp=90.0)
    core.step(0.2)
    assert core.mode.startswith(("navigate", "recovery"))
    assert core.step(0.1) == Twist(0.0, 0.0) and core.mode == "watchdog: scan stale"  # the clock went back
    assert core.notices[-1][0] == "clock" and "jumped back 0.10 s" in core.notices[-1][1]
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.12, stamp=90.1)
    core.on_scan(scan, 0.12, stamp=90.1)
    core.step(0.15)
    assert core.mode.startswith(("navigate", "recovery"))


def test_a_scans_latency_is_to_its_first_command_and_only_when_that_command_drives() -> None:
    """A scan answered while idle has no latency, and the command a goal that came after it makes drive a period
    later is not its latency either (that read as ~100 ms ticks at each new goal); the next scan's is."""
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams
    from hybridnav.types import LaserScan, Pose2D, Twist

    core = NavigatorCore(NodeParams(method="navigation", world="map2", timeout_s=0.5))
    scan = LaserScan(np.full(360, 3.0), np.radians(np.arange(360.0)), 0.12, 3.5)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.0)
    core.on_scan(scan, 0.0, wall=100.0)
    core.step(0.0)
    core.note_published(100.002)  # idle: no goal
    core.on_goal(1.5, 1.5)
    core.on_odom(Pose2D(-1.5, -1.5, 0.0), Twist(0.0, 0.0), 0.1)
    core.step(0.1)  # drives, from the scan already answered
    core.note_published(100.1)
    assert not core.mode.startswith("idle") and list(core.figures.latencies_s) == []
    core.on_scan(scan, 0.2, wall=100.2)
    core.step(0.2)
    core.note_published(100.205)
    core.step(0.25)  # the timer's tick from the same scan: counted once
    core.note_published(100.25)
    assert list(core.figures.latencies_s) == pytest.approx([0.005])
