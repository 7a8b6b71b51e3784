"""Pose sources and the moving-obstacle tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav.planning.costmap import Costmap
from hybridnav.planning.localization import GroundTruthPose, NoisyPose, OdometryPose, make_pose_source
from hybridnav.planning.tracker import ObstacleTracker
from hybridnav.types import LaserScan, Pose2D, Twist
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
