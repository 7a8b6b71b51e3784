"""Pose sources, the moving-obstacle tracker, the classical navigator in closed loop, the evaluation harness."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from hybridnav.eval.report import write_outputs
from hybridnav.eval.runner import EpisodeRecord, evaluate
from hybridnav.eval.spec import RunSpec
from hybridnav.eval.stats import bootstrap_interval, mean_interval, summarize, wilson_interval
from hybridnav.planning.costmap import Costmap
from hybridnav.planning.localization import GroundTruthPose, NoisyPose, OdometryPose, make_pose_source
from hybridnav.planning.tracker import ObstacleTracker
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist
from hybridnav.world.registry import load_map


def test_noisy_pose_has_bounded_drifting_bias_and_gaussian_noise() -> None:
    src = NoisyPose()
    src.reset(Pose2D(0, 0, 0), np.random.default_rng(0))
    errs = []
    for _ in range(3000):
        est = src.estimate(Pose2D(1.0, 2.0, 0.5), Twist(0.2, 0.0), 0.1)
        errs.append((est.x - 1.0, est.y - 2.0, est.theta - 0.5))
        assert math.hypot(*src.bias[:2]) <= src.bias_max_xy_m + 1e-12
        assert abs(src.bias[2]) <= src.bias_max_theta_rad + 1e-12
    e = np.array(errs)
    step = np.diff(e, axis=0)
    # consecutive errors differ by the per-step noise (the bias moves slowly)
    assert np.std(step[:, 0]) == pytest.approx(math.sqrt(2) * 0.02, rel=0.1)
    assert np.abs(e[:, 0]).max() < 0.2


def test_ground_truth_and_odometry_sources() -> None:
    gt = GroundTruthPose()
    gt.reset(Pose2D(0, 0, 0), np.random.default_rng(0))
    assert gt.estimate(Pose2D(1, 2, 3), Twist(), 0.1) == Pose2D(1, 2, 3)
    odo = OdometryPose(slip_v=0.0, slip_w=0.0)
    odo.reset(Pose2D(0.0, 0.0, 0.0), np.random.default_rng(0))
    for _ in range(10):
        est = odo.estimate(Pose2D(9, 9, 9), Twist(0.2, 0.0), 0.1)  # ignores the measured pose: dead reckoning
    assert (est.x, est.y) == pytest.approx((0.2, 0.0))
    drift = OdometryPose(slip_v=0.05, slip_w=0.05)
    drift.reset(Pose2D(0.0, 0.0, 0.0), np.random.default_rng(1))
    for _ in range(300):
        est = drift.estimate(Pose2D(0, 0, 0), Twist(0.2, 0.5), 0.1)
    assert est != Pose2D(0, 0, 0)
    with pytest.raises(ValueError, match="did you mean 'noisy'"):
        make_pose_source("noisey")


def test_tracker_estimates_a_moving_cylinder_velocity() -> None:
    cm = Costmap.from_world(load_map("map1"))
    tracker = ObstacleTracker(cm)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    pose = Pose2D(-1.0, 0.0, 0.0)
    cx, cy, r, vy = 0.0, -0.5, 0.15, 0.2
    for k in range(12):
        t = 0.1 * k
        y = cy + vy * t
        # exact ranges to a circle from the robot
        d = np.full(360, np.inf)
        for j, a in enumerate(angles):
            dx, dy = math.cos(a), math.sin(a)
            fx, fy = pose.x - cx, pose.y - y
            b = fx * dx + fy * dy
            c = fx * fx + fy * fy - r * r
            if b < 0 and b * b - c >= 0:
                d[j] = -b - math.sqrt(b * b - c)
        markable = tracker.update(pose, Twist(0.0, 0.0), LaserScan(d, angles, 0.12, 3.5), t)
    pred = tracker.predictions(pose)
    assert len(pred) == 1
    x, yy, pvx, pvy, pr = pred[0]
    # the centre is estimated from the visible arc: within 8 cm along the view ray, 6 cm across it
    assert x == pytest.approx(cx, abs=0.08) and yy == pytest.approx(cy + vy * 1.1, abs=0.06)
    assert pvx == pytest.approx(0.0, abs=0.05) and pvy == pytest.approx(vy, abs=0.05)
    assert 0.08 < pr < 0.3
    assert not markable[np.isfinite(d)].any()  # a moving track is predicted, not marked


def test_wilson_and_mean_intervals() -> None:
    lo, hi = wilson_interval(198, 200)
    assert lo < 0.99 < hi and hi <= 1.0 and lo == pytest.approx(0.9643, abs=1e-3)
    m, (a, b) = mean_interval([1.0, 2.0, 3.0, 4.0])
    assert m == 2.5 and (a, b) == pytest.approx((2.5 - 3.182 * 1.2910 / 2, 2.5 + 3.182 * 1.2910 / 2), abs=1e-3)


def test_bootstrap_intervals_stay_in_the_range_of_the_quantity() -> None:
    # three successes, one slow: the t interval of the mean goes below zero, the bootstrap one cannot
    times = [3.0, 4.0, 40.0]
    assert mean_interval(times)[1][0] < 0
    m, (lo, hi) = bootstrap_interval(times)
    assert m == pytest.approx(47 / 3) and 3.0 <= lo < m < hi <= 40.0
    assert bootstrap_interval(times) == (m, (lo, hi))  # seeded
    assert bootstrap_interval([5.0]) == (5.0, (5.0, 5.0)) and bootstrap_interval([2.0, 2.0]) == (2.0, (2.0, 2.0))
    # on many samples it agrees with the t interval
    x = np.random.default_rng(1).normal(10.0, 2.0, 400)
    _, (tlo, thi) = mean_interval(x)
    _, (blo, bhi) = bootstrap_interval(x)
    assert blo == pytest.approx(tlo, abs=0.05) and bhi == pytest.approx(thi, abs=0.05)
    # the summary says how many episodes each mean is over
    recs = [
        EpisodeRecord(i, i, i < 3, False, i >= 3, 1.0, 10, 5.0 * (i + 1), 1.0, 1.0, 0.5, [0, 0, 0], [1, 1])
        for i in range(6)
    ]
    s = summarize("navigation", "map1", recs)
    assert (s["mean_time_s_n"], s["mean_reward_n"]) == (3, 6) and s["mean_time_s_ci95"][0] >= 5.0


@pytest.mark.parametrize("map_name", ["map1", "map3"])
def test_classical_navigator_reaches_targets_with_noisy_localization(map_name: str, tmp_path: pathlib.Path) -> None:
    summary, records = evaluate(RunSpec.create("navigation", map_name, 12, 100, workers=2), progress=False)
    assert summary["episodes"] == 12
    assert summary["success_rate"] >= 0.8, summary
    assert 0 < summary["spl"] <= 1
    for key in (
        "success_rate",
        "collision_rate",
        "timeout_rate",
        "mean_reward",
        "mean_time_s",
        "mean_path_length_m",
        "spl",
    ):
        lo, hi = summary[key + "_ci95"]
        assert lo <= summary[key] <= hi
    # the same seeds give the same episodes
    again, _ = evaluate(RunSpec.create("navigation", map_name, 3, 100, workers=1), progress=False)
    assert [r.reward for r in records[:3]] == [pytest.approx(x) for x in [r.reward for r in _]]
    from hybridnav.world.registry import load_map

    written = write_outputs(summary, records, tmp_path / "out.json", load_map(map_name))
    data = json.loads((tmp_path / "out.json").read_text())
    assert data["method"] == "navigation" and data["map"] == map_name
    assert any(p.endswith(".png") for p in written) and (tmp_path / "out.md").read_text().startswith("| method")
    assert again["episodes"] == 3


def test_summary_from_records_counts_outcomes() -> None:
    recs = [
        EpisodeRecord(i, i, i < 8, i == 8, i == 9, 10.0 * i, 10, 1.0, 1.0, 1.0, 0.5, [0, 0, 0], [1, 1])
        for i in range(10)
    ]
    s = summarize("navigation", "map1", recs)
    assert (s["success_rate"], s["collision_rate"], s["timeout_rate"]) == (0.8, 0.1, 0.1)
    assert s["mean_reward"] == 45.0 and s["spl"] == 0.5


def test_a_recovery_gives_way_to_the_dwa_when_a_moving_obstacle_is_coming() -> None:
    from hybridnav.planning.navigator import ClassicalConfig, ClassicalNavigator

    nav = ClassicalNavigator(load_map("map1"), ClassicalConfig(track_moving=False), GroundTruthPose())
    nav.reset((1.5, 1.5), rng=np.random.default_rng(0), start=Pose2D(-1.0, -1.0, 0.0))
    k = 360
    scan = LaserScan(np.full(k, np.inf), np.arange(k) * 2 * np.pi / k, 0.12, 3.5)  # nothing near
    obs = NavObservation(scan=scan, pose=Pose2D(-1.0, -1.0, 0.0))
    nav._start_recovery(obs.pose, "test")
    nav._start_recovery(obs.pose, "test")  # the second level: rotate in place, some 40 periods
    assert nav.mode == "recovery:rotate" and len(nav._recovery) > 10
    nav.dynamic = np.zeros((0, 5))
    nav.act(obs)
    assert nav._recovery and "recoveries_aborted" not in nav.stats  # nothing coming: it keeps rotating
    nav.dynamic = np.array([[-0.4, -1.0, -0.3, 0.0, 0.15]])  # 0.6 m ahead, coming at 0.3 m/s
    nav.act(obs)
    assert not nav._recovery and nav.stats["recoveries_aborted"] == 1 and nav.mode == "navigate"
