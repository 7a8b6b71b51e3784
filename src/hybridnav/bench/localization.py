"""``hybridnav bench localization``: the AMCL particle filter's accuracy while the navigator drives, and its speed.

Accuracy: ``episodes`` seeded episodes of the classical navigator driving on its AMCL estimate on each map; every
control period the estimate is compared with the true pose. Beside it, on the same drives, two shadow sources
that the navigator does not use: odometry-only (the same simulated wheel odometry from the same initial pose,
without the scan) and the old ``noisy`` source (ground truth + bounded drifting bias + jitter).
Global localization: the same drives from particles spread over the whole free space; an episode counts as
converged when the estimate ends within 0.3 m and 0.3 rad of the truth.

Speed: one filter update (motion model, likelihood field, low-variance resampling with KLD, estimate) at a fixed
particle count (min = max) and 60 beams, against the same update done by the plain-Python references in
:mod:`hybridnav.planning.reference` that the tests hold the kernels equal to.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hybridnav.geometry import wrap_angle
from hybridnav.planning.amcl import AmclConfig, AmclPose

LOCALIZATION_MAPS = ("map1", "map2", "map3", "turtlebot3_world", "aws_small_house")
CONVERGED_M = 0.3
CONVERGED_RAD = 0.3
#: global localization needs more particles than tracking (AMCL's 2000 leaves most poses without a particle near)
GLOBAL_PARTICLES = 5000


def _in_rotated_copy(est: np.ndarray, true: np.ndarray, map_name: str) -> bool:
    """Whether ``est`` is within the convergence radius of ``true`` turned by 90, 180 or 270 deg about the centre of
    the map's bounds: the other poses a four-fold symmetric map (map1's square) cannot tell from the true one."""
    from hybridnav.world.registry import load_map

    x0, y0, x1, y1 = load_map(map_name).bounds
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    for k in (1, 2, 3):
        a = k * math.pi / 2
        c, s = math.cos(a), math.sin(a)
        rx = cx + c * (true[0] - cx) - s * (true[1] - cy)
        ry = cy + s * (true[0] - cx) + c * (true[1] - cy)
        if math.hypot(est[0] - rx, est[1] - ry) <= CONVERGED_M and _angle(est[2] - true[2] - a) <= CONVERGED_RAD:
            return True
    return False


def _angle(a: float) -> float:
    return abs(wrap_angle(a))


def drive_episodes(
    map_name: str,
    episodes: int,
    seed: int = 0,
    config: AmclConfig | None = None,
    progress: Callable[[str], None] | None = None,
    closed_loop: bool = True,
) -> dict[str, Any]:
    """Run the classical navigator for ``episodes`` seeded episodes of ``map_name``, on the AMCL estimate
    (``closed_loop``) or on the true pose with AMCL running beside it; per-step errors of AMCL, odometry-only and
    the noisy source, the update times, the outcomes."""
    import hybridnav.envs  # noqa: F401  (registers the envs)
    from hybridnav.closed_loop import closed_loop_step, start_episode
    from hybridnav.envs.nav import NavEnv
    from hybridnav.navigation.classical import ClassicalNavigator
    from hybridnav.navigation.factory import build_navigator, method_spec, options_for
    from hybridnav.planning.localization import NoisyPose
    from hybridnav.types import Pose2D

    opts = options_for("navigation", {"pose": "amcl"})
    env = NavEnv(map=map_name, lidar={"beams": method_spec("navigation").beams(opts, map_name)})
    nav = build_navigator("navigation", env.sim.world, env.config.robot_config(), opts, map_name=map_name)
    assert isinstance(nav, ClassicalNavigator)
    from hybridnav.closed_loop import observation
    from hybridnav.planning.localization import GroundTruthPose

    amcl = AmclPose(env.sim.world, config)
    nav.pose_source = amcl if closed_loop else GroundTruthPose()
    err: dict[str, list[float]] = {"amcl": [], "odometry": [], "noisy": []}
    head: dict[str, list[float]] = {"amcl": [], "odometry": [], "noisy": []}
    updates: list[float] = []
    particles: list[int] = []
    final: list[tuple[float, float]] = []
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    successes = 0
    for i in range(episodes):
        info = start_episode(env, nav, seed + i, np.random.default_rng([seed, i]))
        noisy = NoisyPose()
        noisy.reset(Pose2D.from_array(info["pose"]), np.random.default_rng([seed, i, 3]))
        if not closed_loop:
            amcl.reset(Pose2D.from_array(info["pose"]), np.random.default_rng([seed, i]))
        done = False
        while not done:
            st = closed_loop_step(env, nav, info)
            info, done = st.info, st.terminated or st.truncated
            p = Pose2D.from_array(info["pose"])
            a = nav.pose_estimate
            if not closed_loop:
                o = observation(env, info)
                a = amcl.estimate(o.pose, o.velocity, nav.dt, o.scan)
            est = {"amcl": a, "odometry": amcl.odometry, "noisy": noisy.estimate(p, st.command, nav.dt)}
            for k, e in est.items():
                if e is None:
                    continue
                err[k].append(math.hypot(e.x - p.x, e.y - p.y))
                head[k].append(_angle(e.theta - p.theta))
            particles.append(len(amcl.particles))
        e = nav.pose_estimate if closed_loop else a
        assert e is not None
        p = Pose2D.from_array(info["pose"])
        final.append((math.hypot(e.x - p.x, e.y - p.y), _angle(e.theta - p.theta)))
        pairs.append((e.as_array(), p.as_array()))
        updates += amcl.update_times_s
        successes += bool(info["success"])
        if progress is not None:
            progress(f"{map_name}: {i + 1}/{episodes} episodes, median error {statistics.median(err['amcl']):.3f} m")
    return {
        "err": err,
        "head": head,
        "updates": updates,
        "particles": particles,
        "final_poses": final,
        "final_pairs": pairs,
        "success": successes / max(episodes, 1),
        "beams": amcl.config.max_beams,
    }


def _errors(prefix: str, err: list[float], head: list[float]) -> dict[str, float]:
    e = np.asarray(err)
    return {
        f"{prefix}median_position_error_m": float(np.median(e)),
        f"{prefix}p95_position_error_m": float(np.percentile(e, 95)),
        f"{prefix}median_heading_error_rad": float(np.median(head)),
    }


def bench_tracking(
    map_name: str, episodes: int, seed: int = 0, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """The tracking record of one map (AMCL's defaults, initial pose given)."""
    d = drive_episodes(map_name, episodes, seed, progress=progress)
    rec: dict[str, Any] = {
        "case": "tracking",
        "map": map_name,
        "episodes": episodes,
        "success": d["success"],
        "particles": float(np.median(d["particles"])),
        "beams": d["beams"],
        "median_update_ms": 1e3 * statistics.median(d["updates"]) if d["updates"] else math.nan,
        "updates": len(d["updates"]),
        "steps": len(d["err"]["amcl"]),
    }
    rec.update(_errors("", d["err"]["amcl"], d["head"]["amcl"]))
    rec.update(_errors("odometry_", d["err"]["odometry"], d["head"]["odometry"]))
    rec.update(_errors("noisy_", d["err"]["noisy"], d["head"]["noisy"]))
    return rec


def bench_global(
    map_name: str, episodes: int, seed: int = 0, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Global localization (uniform start, recovery on) beside a navigator that drives on the true pose: the share
    of episodes whose estimate ends converged."""
    cfg = AmclConfig(
        global_localization=True, recovery_alpha_slow=0.001, recovery_alpha_fast=0.1, max_particles=GLOBAL_PARTICLES
    )
    d = drive_episodes(map_name, episodes, seed, cfg, progress=progress, closed_loop=False)
    ok = [pe <= CONVERGED_M and he <= CONVERGED_RAD for pe, he in d["final_poses"]]
    sym = [_in_rotated_copy(est, true, map_name) for est, true in d["final_pairs"]]
    return {
        "case": "global",
        "map": map_name,
        "episodes": episodes,
        "max_particles": GLOBAL_PARTICLES,
        "converged_share": float(np.mean(ok)),
        "rotated_copy_share": float(np.mean(sym)),
        "median_final_error_m": float(np.median([f[0] for f in d["final_poses"]])),
        "success": d["success"],
        "particles": float(np.median(d["particles"])),
        "beams": d["beams"],
        "median_update_ms": 1e3 * statistics.median(d["updates"]) if d["updates"] else math.nan,
    }


def _update_case(map_name: str, particles: int, seed: int) -> tuple[AmclPose, Any, tuple[float, float, float]]:
    """A filter with ``particles`` particles spread around a pose on the map, and a scan taken there."""
    import hybridnav.envs  # noqa: F401
    from hybridnav.closed_loop import observation
    from hybridnav.envs.nav import NavEnv

    env = NavEnv(map=map_name, lidar={"beams": 360})
    _, info = env.reset(seed=seed)
    scan = observation(env, info).scan
    cfg = AmclConfig(min_particles=particles, max_particles=particles)
    f = AmclPose(env.sim.world, cfg)
    from hybridnav.types import Pose2D

    f.reset(Pose2D.from_array(info["pose"]), np.random.default_rng(seed))
    return f, scan, (0.05, 0.25, -0.03)


def reference_update(f: AmclPose, scan: Any, delta: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray:
    """One filter update done by the plain-Python references (motion, likelihood per particle, low-variance
    resampling, KLD count); returns the new particles."""
    from hybridnav.planning import reference as R

    cfg = f.config
    n = len(f.particles)
    p = R.motion_update_reference(
        f.particles, delta, rng.standard_normal((n, 3)), (cfg.alpha1, cfg.alpha2, cfg.alpha3, cfg.alpha4)
    )
    k = len(scan.ranges)
    idx = np.unique(np.linspace(0, k - 1, min(cfg.max_beams, k)).round().astype(np.int64))
    dist = f.field.distance_m
    w = np.array(
        [
            f.weights[j]
            * R.likelihood_reference(
                p[j],
                scan.ranges[idx],
                scan.angles[idx],
                dist,
                f.field.origin,
                f.field.resolution,
                scan.range_min,
                scan.range_max,
                cfg.z_hit,
                cfg.z_rand,
                cfg.sigma_hit,
                cfg.laser_likelihood_max_dist,
            )
            for j in range(n)
        ]
    )
    w /= w.sum()
    draws = R.low_variance_reference(w, cfg.max_particles, float(rng.random()))
    cand = p[draws][rng.permutation(cfg.max_particles)]
    count = R.kld_count_reference(
        cand, cfg.bin_xy_m, cfg.bin_theta_rad, cfg.pf_err, cfg.pf_z, cfg.min_particles, cfg.max_particles
    )
    return np.asarray(cand[:count])


def bench_update(
    map_name: str = "map2", particles: int = 2000, repeats: int = 200, reference_repeats: int = 3, seed: int = 0
) -> dict[str, Any]:
    """Median time of one filter update at ``particles`` x 60 beams, and the references' time for the same."""
    f, scan, delta = _update_case(map_name, particles, seed)
    start = f.particles.copy()
    f.update(scan, delta)  # compile / warm up
    ours = []
    for _ in range(repeats):
        f.particles = start.copy()
        f.weights = np.full(particles, 1.0 / particles)
        t0 = time.perf_counter()
        f.update(scan, delta)
        ours.append(time.perf_counter() - t0)
    ref = []
    rng = np.random.default_rng(seed)
    for _ in range(reference_repeats):
        f.particles = start.copy()
        f.weights = np.full(particles, 1.0 / particles)
        t0 = time.perf_counter()
        reference_update(f, scan, delta, rng)
        ref.append(time.perf_counter() - t0)
    m, r = statistics.median(ours), statistics.median(ref)
    return {
        "case": "update",
        "map": map_name,
        "particles": particles,
        "beams": f.config.max_beams,
        "median_update_ms": 1e3 * m,
        "reference_median_update_ms": 1e3 * r,
        "speedup": r / m,
        "repeats": repeats,
        "reference_repeats": reference_repeats,
    }


def run_localization_bench(
    maps: tuple[str, ...] = LOCALIZATION_MAPS,
    episodes: int = 50,
    seed: int = 0,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """The update timing, then tracking on every map and global localization on map1 and map2."""
    if quick:
        episodes = min(episodes, 5)
    recs = [bench_update(repeats=30 if quick else 200, reference_repeats=1 if quick else 3, seed=seed)]
    for m in maps:
        recs.append(bench_tracking(m, episodes, seed, progress))
    for m in ("map1", "map2"):
        if m in maps:
            recs.append(bench_global(m, episodes, seed, progress))
    return recs


def default_progress(msg: str) -> None:
    print(f"\r  {msg}", end="", file=sys.stderr, flush=True)


__all__ = ["bench_global", "bench_tracking", "bench_update", "drive_episodes", "run_localization_bench"]
