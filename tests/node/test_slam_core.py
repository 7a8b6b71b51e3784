"""The live SLAM node's core (no ROS library): fed the simulator's scans and drifting odometry as a robot's
drivers would send them, it publishes map -> odom near the truth and maps; it stops publishing map -> odom when
matching fails for longer than its timeout; it saves and finishes the map."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.config import ConfigError
from hybridnav.geometry import compose
from hybridnav.node.slam import SlamCore, SlamNodeParams
from hybridnav.types import LaserScan, Pose2D, Twist


def _drive(
    core: SlamCore,
    steps: int,
    kidnap_at: int | None = None,
    world: str | None = None,
    start: tuple[float, float, float] | None = None,
    kidnap_to: tuple[float, float, float] = (0.0, -1.8, 0.0),
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Turn and drive the simulated robot in map2 (or the map file ``world``, from ``start``), feeding the core;
    returns (true pose, odometry) per step."""
    from hybridnav.envs.nav import NavEnv
    from hybridnav.planning.localization import OdometryPose
    from hybridnav.world.registry import load_map

    kw = {"world": load_map(world)} if world is not None else {}
    env = NavEnv(map="map2", lidar={"beams": 360, "noise_std_m": 0.01}, **kw)
    env.reset(seed=0)
    sim = env.sim
    if start is not None:
        sim.place(0, start, None)
    lc = env.config.lidar
    odo = OdometryPose(slip_v=0.05, slip_w=0.05)
    rng = np.random.default_rng(0)
    odo.reset(Pose2D(*sim.poses[0]), rng)
    vel = Twist(0.0, 0.0)
    out = []
    for k in range(steps):
        t = 0.1 * k
        odom = odo.estimate(Pose2D(*sim.poses[0]), vel, 0.1) if k else Pose2D(*sim.poses[0])
        core.on_odom(odom, t)
        scan = LaserScan(np.asarray(sim.scans[0], float).copy(), np.asarray(sim.angles), lc.min_range_m, lc.max_range_m)
        core.on_scan(scan, t)
        with core._wake:
            scan_, stamp = core._scans.popleft()
        core.process(scan_, stamp)
        out.append((sim.poses[0].astype(float).copy(), odom.as_array()))
        if kidnap_at is not None and k == kidnap_at:
            sim.poses[0] = kidnap_to
        w = 0.8 if (k // 60) % 2 == 0 else 0.0
        sim.step(np.asarray([env.config.robot.to_action(Twist(0.12 if w == 0 else 0.0, w))]))
        vel = Twist(float(sim.vels[0, 0]), float(sim.vels[0, 1]))
    return out


@needs_extra("slam")
def test_the_core_tracks_the_robot_publishes_the_map_and_writes_it(tmp_path: pathlib.Path) -> None:
    tfs: list[tuple[Pose2D, float]] = []
    maps: list[object] = []
    params = SlamNodeParams(out=str(tmp_path / "m"))
    core = SlamCore(params, lambda g, t: maps.append(g), lambda p, t: tfs.append((p, t)))
    steps = _drive(core, 200)
    assert core.counts["keyframes"] > 5 and core.counts["weak"] == 0 and len(tfs) == 200
    # map -> odom composed with the odometry is the robot's pose in the map (the first odometry pose's frame,
    # which is the world's here): near the truth although the odometry drifts
    errs, odo_errs = [], []
    for (truth, odom), (tf, _) in zip(steps, tfs, strict=True):
        c, s = math.cos(tf.theta), math.sin(tf.theta)
        est = (tf.x + c * odom[0] - s * odom[1], tf.y + s * odom[0] + c * odom[1])
        errs.append(math.hypot(est[0] - truth[0], est[1] - truth[1]))
        odo_errs.append(math.hypot(odom[0] - truth[0], odom[1] - truth[1]))
    assert np.mean(errs) < 0.03 and np.mean(errs) < np.mean(odo_errs)
    grid = core.publish_now()
    assert grid is not None and grid.occupied().sum() > 100 and maps
    core.save_snapshot()
    assert (tmp_path / "m" / "map.yaml").is_file() and core.counts["saves"] == 1
    summary = core.shutdown()
    assert summary["counts"]["scans"] == 200 and summary["match_ms"]["median_ms"] < 200
    from hybridnav.world.maps import load_ros_map

    assert (load_ros_map(tmp_path / "m" / "map.yaml").data == 100).sum() > 100


@needs_extra("slam")
def test_map_to_odom_stops_when_matching_fails_longer_than_the_timeout() -> None:
    tfs: list[float] = []
    # without the global search (relocalize_every_s 0); with it, a kidnap in map2 may be answered by a look-alike
    # place (the room is the same turned by a quarter): see the test below for a room that is not
    core = SlamCore(SlamNodeParams(lost_timeout_s=1.0, relocalize_every_s=0.0), lambda g, t: None,
                    lambda p, t: tfs.append(t))  # fmt: skip
    _drive(core, 260, kidnap_at=100)
    assert core.counts["weak"] >= 1 and not core.tracking
    lost = core.lost_since
    assert lost is not None and 10.0 <= lost <= 14.0
    # published up to the timeout after the first failed match, never after
    assert max(tfs) <= lost + 1.0 + 1e-9 and len(tfs) < 260


@needs_extra("slam")
def test_a_kidnapped_robot_is_found_on_the_map_and_map_to_odom_follows(tmp_path: pathlib.Path) -> None:
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "explore"))
    from test_explore import _room

    world = _room(tmp_path, "furnished", 6.0, 4.0, furniture=True)
    tfs: list[tuple[float, Pose2D]] = []
    core = SlamCore(SlamNodeParams(lost_timeout_s=1.0), lambda g, t: None, lambda p, t: tfs.append((t, p)))
    out = _drive(core, 300, kidnap_at=130, world=world, start=(1.0, 1.0, 0.0), kidnap_to=(1.5, 2.3, 2.5))
    assert core.counts["weak"] >= 1 and core.counts["relocalized"] == 1 and core.tracking
    # after the kidnap map -> odom jumped to where the robot is: the pose it gives is the true one
    true, odom = out[-1]
    m = tfs[-1][1]
    est = compose(np.array([m.x, m.y, m.theta]), odom)
    assert math.hypot(*(est[:2] - true[:2])) < 0.1 and abs(math.remainder(est[2] - true[2], math.tau)) < 0.05


def test_odometry_between_samples_is_interpolated_and_bad_input_refused() -> None:
    core = SlamCore(SlamNodeParams(), lambda g, t: None, lambda p, t: None)
    assert core.odom_at(0.0) is None
    core.on_odom(Pose2D(0.0, 0.0, 0.0), 1.0)
    core.on_odom(Pose2D(1.0, 0.0, math.pi / 2), 2.0)
    np.testing.assert_allclose(core.odom_at(2.1), [1.0, 0.0, math.pi / 2])
    assert core.odom_at(2.5) is None  # too long after the newest
    mid = core.odom_at(1.5)
    assert mid is not None and mid[2] == pytest.approx(math.pi / 4) and 0.4 < mid[0] < 0.6
    with pytest.raises(ValueError, match="not finite"):
        core.on_odom(Pose2D(math.nan, 0.0, 0.0), 3.0)
    # a scan with no odometry near its stamp is counted and skipped
    core.process(LaserScan(np.ones(8), np.linspace(-3, 3, 8), 0.1, 3.5), 10.0)
    assert core.counts["no_odometry"] == 1 and core.counts["scans"] == 0
    for bad in ({"odom_source": "gps"}, {"lost_timeout_s": 0.0}, {"map_update_interval": math.inf},
                {"missing_ray_fraction": 2.0}):  # fmt: skip
        with pytest.raises(ConfigError):
            SlamNodeParams(**bad)  # type: ignore[arg-type]


@needs_extra("slam")
def test_the_threads_publish_the_map_and_say_when_the_scans_stop(
    tmp_path: pathlib.Path, caplog: pytest.LogCaptureFixture
) -> None:
    import logging
    import time

    maps: list[float] = []
    core = SlamCore(SlamNodeParams(map_update_interval=0.2, out=str(tmp_path / "m"), save_every_s=0.2),
                    lambda g, t: maps.append(t), lambda p, t: None)  # fmt: skip
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = np.full(360, 2.0)  # inside a round room
    core.start()
    with caplog.at_level(logging.WARNING, logger="hybridnav.node.slam"):
        for k in range(10):
            core.on_odom(Pose2D(0.0, 0.0, 0.2 * k), 0.1 * k)
            core.on_scan(LaserScan(ranges, angles, 0.1, 3.5), 0.1 * k)
            time.sleep(0.05)
        # the scans stop: the map thread says so once they have been gone 2 s (under load it can take longer to get
        # round to it: each of its loops renders and saves)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not any("no scan for" in r.message for r in caplog.records):
            time.sleep(0.1)
    summary = core.shutdown()
    assert summary["counts"]["scans"] >= 1 and maps and summary["counts"]["saves"] >= 1
    assert any("no scan for" in r.message for r in caplog.records)
    assert (tmp_path / "m" / "map.yaml").is_file()


@needs_extra("slam")
def test_a_scan_that_arrives_before_its_odometry_waits_for_it() -> None:
    """The simulator (and many drivers) publish a scan before the odometry of the same instant: the scan is matched
    with the odometry at its stamp, not with the sample of the step before."""
    import threading

    core = SlamCore(SlamNodeParams(odom_wait_s=2.0), lambda g, t: None, lambda p, t: None)
    core.on_odom(Pose2D(0.0, 0.0, 0.0), 0.9)
    late = threading.Timer(0.2, lambda: core.on_odom(Pose2D(0.1, 0.0, 0.3), 1.0))
    late.start()
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    core.process(LaserScan(np.full(360, 2.0), angles, 0.1, 3.5), 1.0)
    late.join()
    assert core.builder.odom[-1] == pytest.approx((0.1, 0.0, 0.3)) and core.counts["odom_late"] == 0
    # none at all within the wait: the newest sample within 0.2 s is used, and the scan counted as late
    core = SlamCore(SlamNodeParams(odom_wait_s=0.05), lambda g, t: None, lambda p, t: None)
    core.on_odom(Pose2D(0.0, 0.0, 0.0), 0.9)
    core.process(LaserScan(np.full(360, 2.0), angles, 0.1, 3.5), 1.0)
    assert core.builder.odom[-1] == pytest.approx((0.0, 0.0, 0.0)) and core.counts["odom_late"] == 1
    with pytest.raises(ConfigError, match="odom_wait_s"):
        SlamNodeParams(odom_wait_s=-1.0)


@needs_extra("slam")
def test_the_warm_up_drive_runs_matching_loop_closure_and_the_final_map() -> None:
    """The nodes compile every live kernel before the first scan: the warm-up's lap closes a loop."""
    from hybridnav.node.slam import warm_up

    out = warm_up(SlamNodeParams())
    assert out["loop_attempts"] >= 1 and out["loops"] >= 1 and out["weak_matches"] == 0, out


def test_scans_wait_for_a_busy_matcher_up_to_queue_s_and_older_ones_are_dropped_and_counted() -> None:
    core = SlamCore(SlamNodeParams(queue_s=1.5), lambda g, t: None, lambda p, t: None)  # no threads: all queue
    angles = np.radians(np.arange(360.0))
    scan = LaserScan(np.full(360, 2.0), angles, 0.12, 3.5)
    for k in range(20):
        core.on_scan(scan, 10.0 + 0.1 * k)
    stamps = [t for _, t in core._scans]
    assert stamps[0] >= 11.9 - 1.5 - 1e-9 and stamps[-1] == pytest.approx(11.9) and len(stamps) == 16
    assert core.counts["dropped_late"] == 4


@needs_extra("slam")
def test_a_live_node_keeps_the_drive_s_ranges_not_every_scan_s_points() -> None:
    """The points the matcher and the map get are computed from the drive's ranges: those of a scan are the same
    whether asked for at once or at the end."""
    core = SlamCore(SlamNodeParams(), lambda g, t: None, lambda p, t: None)
    angles = np.radians(np.arange(360.0))
    ranges = np.full(360, 2.0)
    ranges[:10], ranges[10:20] = np.inf, np.nan
    for k in range(5):
        core.on_odom(Pose2D(0.01 * k, 0.0, 0.0), 0.2 * k)
        core.process(LaserScan(ranges, angles, 0.12, 3.5), 0.2 * k)
    assert len(core.scan_points) == 5 and core.scan_points[-1].shape == (340, 2)
    np.testing.assert_allclose(np.hypot(*(core.scan_points[2] - core.scans.mount).T), 2.0, rtol=1e-6)
    assert core.free[0].shape == (10, 2)  # the no-return rays, 0.9 x 3.5 m out
    np.testing.assert_allclose(np.hypot(*(core.free[0] - core.scans.mount).T), 0.9 * 3.5, rtol=1e-6)
    with pytest.raises(IndexError):
        core.scan_points[5]
