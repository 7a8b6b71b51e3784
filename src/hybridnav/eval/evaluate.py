"""Closed-loop evaluation of a navigation method: seeded episodes -> metrics with 95% confidence intervals.

Episode i of an evaluation with seed S is the env's ``reset(seed=S + i)`` (same starts and targets for every
method), with its localization noise drawn from ``default_rng([S, i])``.

Metrics: success / collision / timeout rates (Wilson 95% intervals); mean episode reward (the env's reward),
mean time to goal and mean path length over successful episodes, and SPL (success weighted by path length:
``S_i * l_i / max(p_i, l_i)`` with ``l_i`` the shortest collision-free path from the start to the reach circle
around the target, by A* on the static map), each with a t-based 95% interval.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import multiprocessing as mp
import pathlib
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hybridnav.config import ConfigError, unknown_name_message
from hybridnav.envs.config import with_overrides
from hybridnav.envs.nav import NavEnv
from hybridnav.navigation.base import Navigator
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist

log = logging.getLogger(__name__)

#: the LiDAR each method reads by default (the classical stack uses the full LDS-01 scan)
DEFAULT_BEAMS = {"navigation": 360, "hybrid": 360}


@dataclass
class EpisodeRecord:
    """One evaluated episode."""

    index: int
    seed: int
    success: bool
    collision: bool
    timeout: bool
    reward: float
    steps: int
    time_s: float
    path_length_m: float
    shortest_m: float
    spl: float
    start: list[float]
    goal: list[float]
    modes: dict[str, float] = field(default_factory=dict)
    trajectory: list[list[float]] = field(default_factory=list)


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for a proportion k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


_T975 = [
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
]


def mean_interval(x: Sequence[float]) -> tuple[float, tuple[float, float]]:
    """Mean and its t-based 95% interval (NaN when empty)."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return math.nan, (math.nan, math.nan)
    m = float(a.mean())
    if a.size == 1:
        return m, (m, m)
    t = _T975[a.size - 2] if a.size - 1 <= len(_T975) else 1.959963984540054 + 2.4 / (a.size - 1)
    half = t * float(a.std(ddof=1)) / math.sqrt(a.size)
    return m, (m - half, m + half)


def summarize(method: str, map_name: str, records: list[EpisodeRecord], extra: dict[str, Any] | None = None) -> dict:
    """The evaluate JSON: one object with each metric and its ``<name>_ci95``."""
    n = len(records)
    out: dict[str, Any] = {"method": method, "map": map_name, "episodes": n}
    for name, flag in (("success_rate", "success"), ("collision_rate", "collision"), ("timeout_rate", "timeout")):
        k = sum(bool(getattr(r, flag)) for r in records)
        out[name] = k / n if n else math.nan
        out[name + "_ci95"] = list(wilson_interval(k, n))
    ok = [r for r in records if r.success]
    for name, vals in (
        ("mean_reward", [r.reward for r in records]),
        ("mean_time_s", [r.time_s for r in ok]),
        ("mean_path_length_m", [r.path_length_m for r in ok]),
        ("spl", [r.spl for r in records]),
    ):
        m, ci = mean_interval(vals)
        out[name] = m
        out[name + "_ci95"] = list(ci)
    if extra:
        out.update(extra)
    return out


# ---------------------------------------------------------------------------------------------- navigators

#: (env, pose source name, options) -> navigator; options carry e.g. ``policy`` (a file or a map name)
NavigatorFactory = Callable[[NavEnv, str, dict[str, Any]], Navigator]


def _classical(env: NavEnv, pose: str, options: dict[str, Any]) -> Navigator:
    from hybridnav.planning.localization import make_pose_source
    from hybridnav.planning.navigator import ClassicalNavigator

    rc = env.config.robot
    return ClassicalNavigator(
        env.sim.world,
        pose_source=make_pose_source(pose),
        dt_s=env.config.dt_s,
        max_v_mps=rc.max_v_mps,
        min_v_mps=rc.min_v_mps,
        max_w_radps=rc.max_w_radps,
        robot_radius_m=rc.radius_m,
    )


def _policy(method: str, env: NavEnv, pose: str, options: dict[str, Any]) -> Navigator:
    from hybridnav.navigation.policy import ObstacleOverride, PolicyNavigator, load_policy

    policy = load_policy(options.get("policy") or env.config.map, "sac_bc" if method == "hybrid" else method)
    # the hybrid runs the detector itself and hands its policy the column
    detector = None if method == "hybrid" else _detector(options)
    rc = env.config.robot
    avoid = options.get("avoid")
    return PolicyNavigator(
        policy,
        max_v_mps=rc.max_v_mps,
        min_v_mps=rc.min_v_mps,
        max_w_radps=rc.max_w_radps,
        max_range_m=env.config.lidar.max_range_m,
        target_absent_value=env.config.observation.target_absent_value,
        slope=float(options.get("slope", 1.0)),
        override=ObstacleOverride(w_max_radps=rc.max_w_radps, **avoid) if isinstance(avoid, dict) else None,
        detector=detector,
    )


def _detector(options: dict[str, Any]) -> Any:
    from hybridnav.perception.detectors import make_detector

    return make_detector(options.get("detector"), threads=options.get("detector_threads"))


def _hybrid(env: NavEnv, pose: str, options: dict[str, Any]) -> Navigator:
    from hybridnav.navigation.hybrid import HybridConfig, HybridNavigator
    from hybridnav.navigation.policy import PolicyNavigator

    # Algorithm 1's override is off by default here (options["avoid"] turns it on): with the hybrid's own safety
    # shield it measured no better (200 episodes: map2 0.975 / 0.970, map3 0.945 / 0.955 with / without it)
    pol = _policy("hybrid", env, pose, options)
    assert isinstance(pol, PolicyNavigator)
    rc = env.config.robot
    cfg = HybridConfig(**options.get("hybrid", {}))
    limits = (rc.min_v_mps, rc.max_v_mps, rc.max_w_radps)
    hfov = math.radians(env.config.camera.hfov_deg)
    return HybridNavigator(
        pol,
        _classical(env, pose, options),
        detector=_detector(options),
        config=cfg,
        limits=limits,
        hfov_rad=hfov,
        robot_radius_m=rc.radius_m,
    )


#: every method ``evaluate`` can run; the learned ones ("sac", "sac_bc", "bc") take ``policy`` (file or map name)
POLICY_METHODS = ("sac", "sac_bc", "bc")
#: every method ``evaluate`` runs: the paper's Table 1 (``hybrid`` = "Navigation with SAC", the sac_bc policy)
METHODS: dict[str, NavigatorFactory] = {
    "navigation": _classical,
    **{m: functools.partial(_policy, m) for m in POLICY_METHODS},
    "hybrid": _hybrid,
}


def make_navigator(method: str, env: NavEnv, pose: str = "noisy", options: dict[str, Any] | None = None) -> Navigator:
    """The navigator for ``method`` driving ``env`` (``options``: method-specific, e.g. ``policy``, ``slope``)."""
    if method not in METHODS:
        raise ConfigError(unknown_name_message("method", method, METHODS))
    return METHODS[method](env, pose, dict(options or {}))


def policy_beams(method: str, options: dict[str, Any] | None, map_name: str) -> int | None:
    """The LiDAR beam count a learned method's policy reads (None for other methods)."""
    if method == "hybrid":
        return None  # the classical half reads the full scan; the policy resamples it
    if method not in POLICY_METHODS:
        return None
    from hybridnav.navigation.policy import load_policy

    return load_policy((options or {}).get("policy") or map_name, method).obs_dim - 1


def observation(env: NavEnv, info: dict[str, Any]) -> NavObservation:
    """The navigator's view of the env now: scan, measured (true) pose, velocity, target column."""
    sim = env.sim
    lc = env.config.lidar
    scan = LaserScan(sim.scans[0].copy(), sim.angles, lc.min_range_m, lc.max_range_m)
    v = info["velocity"]
    col = float(sim.obs[0, 0]) if info["target_visible"] else None
    return NavObservation(
        scan=scan,
        pose=Pose2D.from_array(info["pose"]),
        velocity=Twist(float(v[0]), float(v[1])),
        target_column=col,
        time_s=float(info["time_s"]),
        frame=info.get("frame"),
    )


def shortest_length(env: NavEnv, start: np.ndarray, goal: np.ndarray) -> float:
    """Length (m) of the shortest collision-free path from ``start`` to within the reach radius of ``goal``."""
    from hybridnav.planning.astar import AStarPlanner
    from hybridnav.planning.costmap import Costmap, CostmapConfig, PlanningError

    key = "_spl_costmap"
    cm = getattr(env, key, None)
    if cm is None:
        cm = Costmap.from_world(
            env.sim.world, CostmapConfig(inflation_radius_m=0.0, inscribed_radius_m=env.config.robot.radius_m)
        )
        setattr(env, key, cm)
    try:
        res = AStarPlanner(cost_multiplier=0.0, goal_tolerance_m=0.5).plan(cm, (start[0], start[1]), (goal[0], goal[1]))
    except PlanningError:
        return float(math.hypot(*(goal[:2] - start[:2]))) - env.config.task.reach_radius_m
    if res.path is None:
        return float("nan")
    return max(0.0, res.path.length_m - env.config.task.reach_radius_m)


def run_episode(env: NavEnv, nav: Navigator, index: int, seed: int, keep_trajectory: bool = False) -> EpisodeRecord:
    """One closed-loop episode of ``nav`` in ``env`` (reset with ``seed + index``)."""
    _, info = env.reset(seed=seed + index)
    start = info["pose"].copy()
    goal = info["goal"].copy()
    nav.reset((float(goal[0]), float(goal[1])), env.sim.world, np.random.default_rng([seed, index]))
    traj = [start.tolist()]
    total = 0.0
    modes: dict[str, int] = {}
    terminated = truncated = False
    steps = 0
    length = 0.0
    rc = env.config.robot
    while not (terminated or truncated):
        cmd = nav.act(observation(env, info)).clamped(rc.min_v_mps, rc.max_v_mps, rc.max_w_radps)
        modes[nav.mode] = modes.get(nav.mode, 0) + 1
        a = np.array([_normalize(cmd.v, rc.min_v_mps, rc.max_v_mps), cmd.w / rc.max_w_radps], dtype=np.float32)
        prev = info["pose"]
        _, r, terminated, truncated, info = env.step(a)
        total += r
        steps += 1
        length += float(math.hypot(info["pose"][0] - prev[0], info["pose"][1] - prev[1]))
        if keep_trajectory:
            traj.append(info["pose"].tolist())
    shortest = shortest_length(env, start, goal)
    success = bool(info["success"])
    spl = (shortest / max(length, shortest)) if success and shortest > 0 else (1.0 if success else 0.0)
    return EpisodeRecord(
        index=index,
        seed=seed + index,
        success=success,
        collision=bool(info["collision"]),
        timeout=bool(truncated and not terminated),
        reward=float(total),
        steps=steps,
        time_s=float(info["time_s"]),
        path_length_m=length,
        shortest_m=shortest,
        spl=float(spl),
        start=start.tolist(),
        goal=goal.tolist(),
        modes={k: v / steps for k, v in modes.items()},
        trajectory=traj if keep_trajectory else [],
    )


def _normalize(v: float, lo: float, hi: float) -> float:
    """Inverse of Eq. 1's scaling for v in [lo, hi] -> [-1, 1]."""
    return float(np.clip(2.0 * (v - lo) / (hi - lo) - 1.0, -1.0, 1.0)) if hi > lo else 0.0


# ---------------------------------------------------------------------------------------------- parallel runs

_WORKER: dict[str, Any] = {}


def _init_worker(method: str, env_kwargs: dict[str, Any], pose: str, options: dict[str, Any]) -> None:
    # an initializer that raises makes multiprocessing start a new worker, forever: keep the error for _work
    try:
        env = NavEnv(**env_kwargs)
        _WORKER["env"] = env
        _WORKER["nav"] = make_navigator(method, env, pose, options)
    except Exception as e:
        _WORKER["error"] = e


def _work(job: tuple[int, int, bool]) -> EpisodeRecord:
    if "error" in _WORKER:
        raise _WORKER["error"]
    index, seed, keep = job
    return run_episode(_WORKER["env"], _WORKER["nav"], index, seed, keep)


def uses_camera(method: str, options: dict[str, Any] | None) -> bool:
    """Whether ``method`` finds the target with a detector on camera frames (all but ``navigation``, unless the
    detector is ``exact``)."""
    spec = str((options or {}).get("detector") or "threshold")
    return method != "navigation" and spec != "exact"


def env_kwargs_for(
    method: str, map_name: str, overrides: dict[str, Any] | None = None, options: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The env a method is evaluated in: the map, and the LiDAR the method reads (a policy: its beam count)."""
    kw: dict[str, Any] = {"map": map_name}
    beams = policy_beams(method, options, map_name) or DEFAULT_BEAMS.get(method)
    if beams:
        kw["lidar"] = {"beams": beams}
    if uses_camera(method, options):
        kw["frames"] = True  # the detector reads the rendered camera frames
    return with_overrides(kw, overrides)


def evaluate(
    method: str,
    map_name: str,
    episodes: int,
    seed: int = 0,
    workers: int | None = None,
    pose: str = "noisy",
    env_overrides: dict[str, Any] | None = None,
    keep_trajectories: int = 9,
    progress: bool = True,
    options: dict[str, Any] | None = None,
) -> tuple[dict[str, Any], list[EpisodeRecord]]:
    """Run ``episodes`` seeded episodes; returns the summary (the evaluate JSON) and the per-episode records.

    ``options`` go to the method (learned methods: ``policy`` = a policy file or a map name for the shipped
    one, ``slope`` = the tanh slope factor)."""
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    options = dict(options or {})
    workers = workers if workers is not None else min(mp.cpu_count(), 8)
    if workers > 1 and "detector_threads" not in options:
        options["detector_threads"] = 1  # one onnxruntime thread per worker process: no oversubscription
    kw = env_kwargs_for(method, map_name, env_overrides, options)
    # fail here, in the parent, on a bad configuration, method or policy (a failing pool initializer restarts forever)
    make_navigator(method, NavEnv(**kw), pose, options)
    jobs = [(i, seed, i < keep_trajectories) for i in range(episodes)]
    t0 = time.perf_counter()
    records: list[EpisodeRecord] = []

    def report(rec: EpisodeRecord) -> None:
        records.append(rec)
        if not progress:
            return
        done = len(records)
        el = time.perf_counter() - t0
        eta = el / done * (episodes - done)
        sr = sum(r.success for r in records) / done
        print(
            f"\r{method} on {map_name}: {done}/{episodes} episodes, success {sr:.3f}, "
            f"{done / el:.2f} episodes/s, ETA {eta:4.0f} s",
            end="",
            file=sys.stderr,
            flush=True,
        )

    if workers <= 1:
        _init_worker(method, kw, pose, options)
        for job in jobs:
            report(_work(job))
    else:
        # spawn, not fork: a fork after numba's OpenMP thread pool has started can deadlock the children
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(method, kw, pose, options)) as pool:
            for rec in pool.imap_unordered(_work, jobs, chunksize=max(1, episodes // (8 * workers))):
                report(rec)
    if progress:
        print(file=sys.stderr)
    records.sort(key=lambda r: r.index)
    summary = summarize(
        method,
        map_name,
        records,
        {
            "seed": seed,
            "pose_source": pose,
            "wall_s": time.perf_counter() - t0,
            "env": kw,
            "localization": _pose_params(pose),
            "options": {k: str(v) for k, v in options.items()},
        },
    )
    return summary, records


def _pose_params(pose: str) -> dict[str, Any]:
    from hybridnav.planning.localization import make_pose_source

    src = make_pose_source(pose)
    return {"name": pose, **{k: v for k, v in vars(src).items() if not k.startswith("_")}}


def write_outputs(
    summary: dict[str, Any], records: list[EpisodeRecord], json_path: str | pathlib.Path, env: NavEnv | None = None
) -> list[str]:
    """Write the summary JSON, a markdown table and, if ``env`` is given, a PNG of kept trajectories next to it."""
    json_path = pathlib.Path(json_path)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(summary, indent=1))
    episodes_path = json_path.with_name(json_path.stem + "_episodes.json")
    episodes_path.write_text(json.dumps([asdict(r) for r in records]))
    md = json_path.with_suffix(".md")
    md.write_text(markdown_table([summary]))
    written = [str(json_path), str(episodes_path), str(md)]
    if env is not None and any(r.trajectory for r in records):
        png = json_path.with_suffix(".png")
        plot_trajectories(
            env, [r for r in records if r.trajectory], png, title=f"{summary['method']} on {summary['map']}"
        )
        written.append(str(png))
    return written


def _fmt(summary: dict[str, Any], name: str, pct: bool = False) -> str:
    v = summary[name]
    lo, hi = summary[name + "_ci95"]
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if pct:
        return f"{100 * v:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"
    return f"{v:.2f} [{lo:.2f}, {hi:.2f}]"


def markdown_table(summaries: list[dict[str, Any]]) -> str:
    """A markdown table of evaluate summaries (values with their 95% intervals)."""
    rows = [
        "| method | map | episodes | success | collision | timeout | mean reward | time to goal (s) | path (m) | SPL |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        rows.append(
            f"| {s.get('column', s['method'])} | {s['map']} | {s['episodes']} | {_fmt(s, 'success_rate', True)} | "
            f"{_fmt(s, 'collision_rate', True)} | {_fmt(s, 'timeout_rate', True)} | {_fmt(s, 'mean_reward')} | "
            f"{_fmt(s, 'mean_time_s')} | {_fmt(s, 'mean_path_length_m')} | {_fmt(s, 'spl')} |"
        )
    return "\n".join(rows) + "\n"


def plot_trajectories(env: NavEnv, records: list[EpisodeRecord], path: pathlib.Path, title: str) -> None:
    """Trajectories (map frame, m) over the map, coloured by outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.envs.render import TopDownRenderer

    r = TopDownRenderer(env.sim)
    x0, _, _, y1 = env.sim.world.bounds
    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    ax.imshow(np.asarray(r.background), extent=(x0, x0 + r.w / r.scale, y1 - r.h / r.scale, y1))
    for rec in records:
        t = np.array(rec.trajectory)
        color = "tab:green" if rec.success else ("tab:red" if rec.collision else "tab:orange")
        ax.plot(t[:, 0], t[:, 1], "-", color=color, lw=1.5)
        ax.plot(t[0, 0], t[0, 1], "o", color="k", ms=3)
        ax.plot(rec.goal[0], rec.goal[1], "s", color="tab:red", ms=5)
    ax.set_title(f"{title} (green: reached, red: collision, orange: timeout)", fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
