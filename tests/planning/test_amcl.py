"""The AMCL particle filter: compiled kernels against the plain-Python references, and the filter's behaviour."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav.config import ConfigError
from hybridnav.geometry import compose, inverse
from hybridnav.planning import reference as R
from hybridnav.planning.amcl import AmclConfig, AmclPose, LikelihoodField, odometry_delta
from hybridnav.planning.amcl_kernels import (
    cluster_mean,
    kld_count,
    kld_limit,
    likelihood_field,
    low_variance_resample,
    motion_update,
)
from hybridnav.planning.localization import make_pose_source
from hybridnav.types import LaserScan, Pose2D, Twist
from hybridnav.world.maps import Box, WorldMap
from hybridnav.world.registry import load_map


def _small_world() -> WorldMap:
    walls = (
        Box(center=(0.0, 1.45), size=(3.0, 0.1)),
        Box(center=(0.0, -1.45), size=(3.0, 0.1)),
        Box(center=(1.45, 0.0), size=(0.1, 3.0)),
        Box(center=(-1.45, 0.0), size=(0.1, 3.0)),
        Box(center=(0.4, -0.3), size=(0.4, 0.6)),
    )
    return WorldMap(name="small", bounds=(-1.5, -1.5, 1.5, 1.5), boxes=walls)


def test_the_distance_field_is_the_exact_distance_to_the_nearest_occupied_cell() -> None:
    cfg = AmclConfig(resolution_m=0.1, laser_likelihood_max_dist=10.0)
    f = LikelihoodField.from_world(_small_world(), cfg)
    want = R.distance_reference(f.occupied, f.resolution)
    assert f.occupied.sum() > 50
    np.testing.assert_allclose(f.distance_m, want, atol=1e-9)
    np.testing.assert_allclose(f.gauss, np.exp(-(want**2) / (2 * cfg.sigma_hit**2)), atol=1e-12)


def test_the_likelihood_kernel_equals_the_reference_per_particle() -> None:
    cfg = AmclConfig(resolution_m=0.1)
    f = LikelihoodField.from_world(_small_world(), cfg)
    rng = np.random.default_rng(1)
    n, k = 300, 60
    parts = np.column_stack([rng.uniform(-1.7, 1.7, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    angles = np.linspace(-math.pi, math.pi, k, endpoint=False)
    ranges = rng.uniform(0.0, 4.0, k)
    ranges[::7] = np.inf
    ranges[3] = np.nan
    rmin, rmax = 0.12, 3.5
    ok = np.isfinite(ranges) & (ranges >= rmin) & (ranges < rmax)
    w = rng.uniform(0.5, 1.5, n)
    w0 = w.copy()
    total = likelihood_field(
        parts,
        w,
        ranges[ok],
        np.cos(angles[ok]),
        np.sin(angles[ok]),
        f.gauss,
        f.outside,
        *f.origin,
        f.resolution,
        cfg.z_hit,
        cfg.z_rand / rmax,
    )
    want = np.array(
        [
            R.likelihood_reference(
                p,
                ranges,
                angles,
                f.distance_m,
                f.origin,
                f.resolution,
                rmin,
                rmax,
                cfg.z_hit,
                cfg.z_rand,
                cfg.sigma_hit,
                cfg.laser_likelihood_max_dist,
            )
            for p in parts
        ]
    )
    np.testing.assert_allclose(w / w0, want, rtol=1e-9)
    assert total == pytest.approx(w.sum())
    assert want.min() >= 1.0 and want.max() > want.min() + 1.0


def test_the_likelihood_is_highest_at_the_true_pose() -> None:
    world = _small_world()
    from hybridnav.closed_loop import observation
    from hybridnav.envs.nav import NavEnv

    env = NavEnv(world=world, lidar={"beams": 360}, map="map1")
    _, info = env.reset(seed=3)
    scan = observation(env, info).scan
    f = LikelihoodField.from_world(world, AmclConfig())
    true = info["pose"]
    offsets = np.array([[0, 0, 0], [0.15, 0, 0], [0, -0.15, 0], [0, 0, 0.15], [0.3, 0.3, 0.3]], dtype=float)
    parts = true + offsets
    w = np.ones(len(parts))
    ok = scan.valid() & (scan.ranges < scan.range_max)
    likelihood_field(
        parts,
        w,
        scan.ranges[ok],
        np.cos(scan.angles[ok]),
        np.sin(scan.angles[ok]),
        f.gauss,
        f.outside,
        *f.origin,
        f.resolution,
        0.5,
        0.5 / scan.range_max,
    )
    assert int(np.argmax(w)) == 0


def test_the_motion_kernel_equals_the_reference_forwards_and_backwards() -> None:
    rng = np.random.default_rng(2)
    parts = np.column_stack([rng.uniform(-2, 2, (200, 2)), rng.uniform(-math.pi, math.pi, 200)])
    for delta in [(0.1, 0.25, -0.05), (math.pi - 0.05, 0.2, 0.02), (0.0, 0.0, 0.3)]:
        noise = rng.standard_normal((200, 3))
        got = parts.copy()
        motion_update(got, *delta, noise, 0.2, 0.2, 0.2, 0.2)
        want = R.motion_update_reference(parts, delta, noise, (0.2, 0.2, 0.2, 0.2))
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_noise_free_motion_moves_every_particle_by_the_odometry_change() -> None:
    old, new = np.array([1.0, 2.0, 0.5]), np.array([1.2, 2.1, 0.9])
    delta = odometry_delta(old, new)
    p = old[None, :].copy()
    motion_update(p, *delta, np.zeros((1, 3)), 0.2, 0.2, 0.2, 0.2)
    np.testing.assert_allclose(p[0], new, atol=1e-12)
    # the same change applied in another frame: the relative motion is kept
    other = np.array([[-3.0, 0.5, -2.0]])
    motion_update(other, *delta, np.zeros((1, 3)), 0.2, 0.2, 0.2, 0.2)
    rel = compose(inverse(old), new)
    np.testing.assert_allclose(compose(inverse(np.array([-3.0, 0.5, -2.0])), other[0]), rel, atol=1e-12)


def test_low_variance_resampling_equals_the_reference_and_keeps_the_counts_proportional() -> None:
    rng = np.random.default_rng(3)
    w = rng.exponential(1.0, 500) ** 3
    w /= w.sum()
    for m in (500, 2000, 37):
        u0 = float(rng.random())
        idx = low_variance_resample(w, m, u0)
        assert idx.tolist() == R.low_variance_reference(w, m, u0)
        counts = np.bincount(idx, minlength=len(w))
        # systematic sampling: each count is the expected m * w_i rounded down or up
        assert np.all(np.abs(counts - m * w) < 1.0 + 1e-9)
        assert np.all(np.diff(idx) >= 0)


def test_kld_limit_and_count_equal_the_reference() -> None:
    for k in range(0, 400, 7):
        assert kld_limit(k, 0.05, 0.99, 500, 2000) == R.kld_limit_reference(k, 0.05, 0.99, 500, 2000)
    # by hand: 49 / 0.1 * (1 - 2/441 + sqrt(2/441) * 0.99)^3 = 490 * 1.19819 = 587.1 -> 588
    assert R.kld_limit_reference(50, 0.05, 0.99, 1, 100000) == 588
    rng = np.random.default_rng(4)
    for spread in (0.05, 0.5, 3.0):
        s = np.column_stack([rng.normal(0, spread, (2000, 2)), rng.uniform(-math.pi, math.pi, 2000) * min(spread, 1)])
        got, bins = kld_count(s, 0.5, math.radians(10), 0.05, 0.99, 500, 2000)
        assert got == R.kld_count_reference(s, 0.5, math.radians(10), 0.05, 0.99, 500, 2000)
        assert 500 <= got <= 2000 and bins >= 1
    # a tight cloud keeps the minimum (AMCL stops once the count exceeds it: 501), a wide one the maximum
    tight = np.column_stack([rng.normal(0, 0.02, (2000, 2)), rng.normal(0, 0.02, 2000)])
    wide = np.column_stack([rng.uniform(-5, 5, (2000, 2)), rng.uniform(-math.pi, math.pi, 2000)])
    assert kld_count(tight, 0.5, math.radians(10), 0.05, 0.99, 500, 2000)[0] == 501
    assert kld_count(wide, 0.5, math.radians(10), 0.05, 0.99, 500, 2000)[0] == 2000


def test_the_estimate_is_the_heaviest_cluster_not_the_mean_of_two_modes() -> None:
    rng = np.random.default_rng(5)
    a = np.column_stack([rng.normal(1.0, 0.05, (600, 2)), rng.normal(0.3, 0.02, 600)])
    b = np.column_stack([rng.normal(-2.0, 0.05, (400, 2)), rng.normal(-2.0, 0.02, 400)])
    parts = np.vstack([a, b])
    w = np.full(1000, 1e-3)
    est = cluster_mean(parts, w, 0.5, math.radians(10), 1.0, 0.8)
    assert est[0] == pytest.approx(1.0, abs=0.02) and est[1] == pytest.approx(1.0, abs=0.02)
    assert est[2] == pytest.approx(0.3, abs=0.01)
    assert est[3] == pytest.approx(0.6, abs=1e-9)


def test_amcl_tracks_the_pose_while_the_navigator_drives_on_it() -> None:
    from hybridnav.bench.localization import drive_episodes

    d = drive_episodes("map2", 3, seed=0)
    amcl = np.asarray(d["err"]["amcl"])
    assert d["success"] == 1.0
    assert np.median(amcl) < 0.06 and np.percentile(amcl, 95) < 0.2
    assert len(d["updates"]) > 20
    assert min(d["particles"]) >= 500 and max(d["particles"]) <= 2000


def test_amcl_corrects_a_wrong_initial_pose_that_odometry_keeps() -> None:
    from hybridnav.bench.localization import drive_episodes

    cfg = AmclConfig(initial_mark_error_xy_m=0.2, initial_mark_error_theta_rad=0.1, initial_sigma_xy_m=0.3)
    d = drive_episodes("turtlebot3_world", 2, seed=1, config=cfg, closed_loop=False)
    n = len(d["err"]["amcl"])
    late = slice(n // 2, n)
    assert np.median(d["err"]["amcl"][late]) < 0.08
    assert np.median(d["err"]["odometry"][late]) > np.median(d["err"]["amcl"][late])


def test_amcl_survives_scans_without_returns_and_follows_odometry() -> None:
    world = load_map("map2")
    src = AmclPose(world)
    src.reset(Pose2D(-1.5, -1.5, 0.0), np.random.default_rng(0))
    angles = np.linspace(0, 2 * math.pi, 360, endpoint=False)
    bad = LaserScan(np.full(360, np.nan), angles, 0.12, 3.5)
    p = Pose2D(-1.5, -1.5, 0.0)
    for _ in range(20):
        p = Pose2D(p.x + 0.02, p.y, 0.0)
        e = src.estimate(p, Twist(0.2, 0.0), 0.1, bad)
        assert all(math.isfinite(v) for v in (e.x, e.y, e.theta))
    assert math.hypot(e.x - p.x, e.y - p.y) < 0.4
    assert src.updates >= 1


def test_amcl_needs_a_map_and_checks_its_config() -> None:
    with pytest.raises(ConfigError, match="needs the map"):
        make_pose_source("amcl")
    with pytest.raises(ConfigError, match="min_particles"):
        AmclConfig(min_particles=3000)
    with pytest.raises(ConfigError, match="sigma_hit"):
        AmclConfig(sigma_hit=float("nan"))
    assert isinstance(make_pose_source("amcl", load_map("map1")), AmclPose)


def test_the_navigator_reaches_targets_on_amcl_through_evaluate() -> None:
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec
    from hybridnav.navigation.factory import options_for

    summary, _ = evaluate(
        RunSpec.create("navigation", "map3", 4, 0, workers=1, options=options_for("navigation", {"pose": "amcl"})),
        progress=False,
    )
    assert summary["success_rate"] >= 0.75
    assert summary["localization"]["name"] == "amcl" and summary["localization"]["max_beams"] == 60
