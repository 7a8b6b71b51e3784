"""One BARN evaluation: a method on the selected worlds, N runs each, by the challenge's protocol
(:mod:`~hybridnav.experiments.barn.protocol`).

A run simulates the Jackal (its profile, ``--robot jackal``) in the world at the profile's control period (20 Hz).
The navigator is mapless: it gets the goal, its odometry and the LiDAR, and plans on a blank map of the area (odom
frame = the world frame at the start, where the odometry starts). What differs between the runs of a world is their
seed: the LiDAR's range noise (the UST-10's 1 mm) and the odometry's slip (``odometry_slip``, the fractional std of
v and w per step). The goal marker the simulator places at the goal lies below the LiDAR's plane: BARN has no
object there.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.distributed import Backend
from hybridnav.experiments.barn.protocol import GOAL, START, TIME_LIMIT_S, RunClock, run_score, world_means
from hybridnav.experiments.barn.worlds import BarnWorld
from hybridnav.sim.config import EnvConfig

#: the robot BARN drives
BARN_ROBOT = "jackal"


@dataclass(frozen=True)
class BarnSpec:
    """What a BARN evaluation runs: the method, runs per world, the seed, the noise, where it runs."""

    method: str = "navigation"
    runs: int = 1
    seed: int = 0
    #: the odometry's slip: fractional std of v and w per control step
    odometry_slip: float = 0.02
    #: processes (None: all cores, at most 8)
    workers: int | None = None
    backend: Backend = field(default_factory=Backend)
    #: the learned methods' policy file (None: the shipped BARN policy)
    policy: str | None = None

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ConfigError(f"--runs must be >= 1, got {self.runs}")
        if not (math.isfinite(self.odometry_slip) and self.odometry_slip >= 0):
            raise ConfigError(f"odometry_slip must be a finite number >= 0, got {self.odometry_slip}")


@dataclass(frozen=True)
class BarnRecord:
    """One run: the protocol's outcome, its time (s, on the protocol's clock) and score, and the path driven."""

    world: int
    run: int
    success: bool
    collided: bool
    timeout: bool
    time_s: float
    score: float
    optimal_time_s: float
    steps: int
    #: the robot's true (x, y) every control step (m, world frame)
    trajectory: np.ndarray
    #: the control steps the learned policy drove (the policy alone: all; the classical methods: 0)
    policy_steps: int = 0

    def row(self) -> dict[str, Any]:
        """The record's fields for JSON and CSV (no trajectory)."""
        return {
            "world": self.world, "run": self.run, "success": self.success, "collided": self.collided,
            "timeout": self.timeout, "time_s": round(self.time_s, 3), "score": round(self.score, 6),
            "optimal_time_s": round(self.optimal_time_s, 4), "steps": self.steps,
            "distance_m": round(self.distance_m, 4), "policy_steps": self.policy_steps,
        }  # fmt: skip

    @property
    def distance_m(self) -> float:
        """The length of the path driven (m)."""
        return float(np.sum(np.hypot(*np.diff(self.trajectory.astype(np.float64), axis=0).T)))


def barn_env_config() -> EnvConfig:
    """The env a BARN run simulates: the Jackal, a goal reached within 1 m, a goal marker below the LiDAR, a step
    limit past the protocol's (which ends the runs itself)."""
    from hybridnav.envs.config import with_profile

    env = with_profile(EnvConfig(map="barn"), BARN_ROBOT)
    env = replace(env, lidar=replace(env.lidar, beams=720))  # the profile's beams (a method choosing none)
    steps = int(math.ceil(2 * TIME_LIMIT_S / env.dt_s))
    return replace(
        env,
        task=replace(env.task, reach_radius_m=1.0, max_steps=steps),
        target=replace(env.target, box_height_m=0.05),
    )


def barn_policy(spec: BarnSpec, method: str) -> Any:
    """The policy ``method`` drives (``spec.policy`` or the shipped BARN policy), None for a classical method; a
    file that is not a BARN policy is a :class:`~hybridnav.policy.PolicyError`."""
    from hybridnav.experiments.barn.learned import check_policy
    from hybridnav.experiments.barn.methods import LEARNED_METHODS
    from hybridnav.policy import NumpyPolicy
    from hybridnav.policy.shipped import barn_policy_path

    if method not in LEARNED_METHODS:
        return None
    path = spec.policy or barn_policy_path()
    policy = NumpyPolicy.load(path)
    check_policy(policy, str(path))
    return policy


def run_world(
    method: str, bw: BarnWorld, run: int, spec: BarnSpec, env_config: EnvConfig | None = None, env: Any = None,
    policy: Any = None,
) -> BarnRecord:  # fmt: skip
    """Run ``run`` of ``method`` on the world ``bw`` (seeded by ``spec.seed``, the world and the run). ``env``: a
    :class:`~hybridnav.envs.nav.NavEnv` of this world to reuse (building one takes longer than many runs' steps);
    the seeded reset makes the run the same either way. ``policy``: what a learned method drives (None: loaded by
    :func:`barn_policy`)."""
    from hybridnav.closed_loop import closed_loop_step
    from hybridnav.envs.nav import NavEnv
    from hybridnav.experiments.barn.methods import barn_navigator
    from hybridnav.navigation.mapless import blank_world
    from hybridnav.planning.localization import OdometryPose
    from hybridnav.types import Pose2D

    cfg = env.config if env is not None else env_config or barn_env_config()
    if env is None:
        env = NavEnv(config=cfg, world=bw.world)
    seeds = np.random.SeedSequence([spec.seed, bw.index, run]).spawn(2)
    _, info = env.reset(seed=int(seeds[0].generate_state(1)[0]), options={"start": START, "goal": GOAL})
    odometry = OdometryPose(spec.odometry_slip, spec.odometry_slip)
    if policy is None:
        policy = barn_policy(spec, method)
    nav = barn_navigator(method, cfg.robot_config(), blank_world(bw.world.bounds), odometry, policy)
    nav.reset(GOAL, nav.world, np.random.default_rng(seeds[1]), start=Pose2D(*START))
    clock = RunClock(cfg.dt_s)
    path = [info["pose"][:2].copy()]
    outcome = None
    while outcome is None:
        step = closed_loop_step(env, nav, info)
        info = step.info
        path.append(info["pose"][:2].copy())
        outcome = clock.after_step(info, step.terminated or step.truncated)
    success = outcome == "success"
    ot = bw.optimal_time_s
    return BarnRecord(
        world=bw.index, run=run, success=success, collided=outcome == "collision", timeout=outcome == "timeout",
        time_s=clock.elapsed_s, score=run_score(success, clock.elapsed_s, ot), optimal_time_s=ot,
        steps=len(path) - 1, trajectory=np.asarray(path, dtype=np.float32),
        policy_steps=int(getattr(nav, "modes", {}).get("policy", 0)),
    )  # fmt: skip


def summarize_barn(records: Sequence[BarnRecord], method: str, spec: BarnSpec, wall_s: float) -> dict[str, Any]:
    """The challenge's figures (means over worlds of each world's mean over its runs) and the run's settings."""
    by: dict[str, dict[int, list[float]]] = {k: {} for k in ("score", "success", "collision", "timeout", "time_s")}
    for r in records:
        for key, val in (("score", r.score), ("success", r.success), ("collision", r.collided),
                         ("timeout", r.timeout)):  # fmt: skip
            by[key].setdefault(r.world, []).append(float(val))
        if r.success:
            by["time_s"].setdefault(r.world, []).append(r.time_s)
    return {
        "method": method,
        "worlds": len({r.world for r in records}),
        "runs_per_world": spec.runs,
        "runs": len(records),
        "score": world_means(by["score"]),
        "success": world_means(by["success"]),
        "collision": world_means(by["collision"]),
        "timeout": world_means(by["timeout"]),
        "time_s": world_means(by["time_s"]),
        "policy_share": float(np.mean([r.policy_steps / max(r.steps, 1) for r in records])) if records else 0.0,
        "seed": spec.seed,
        "odometry_slip": spec.odometry_slip,
        "wall_s": round(wall_s, 1),
    }


# ---------------------------------------------------------------------------------------------- workers


_JOBS: dict[str, Any] = {}


#: where a worker's worlds come from: the worlds themselves, or the source to read them from (a path on this
#: machine and the selection: quicker than receiving them, 0.4 MB of SDF each)
WorldSource = tuple[BarnWorld, ...] | tuple[str, tuple[int, ...] | None]


def _init(method: str, source: WorldSource, spec: BarnSpec) -> None:
    """A worker's state: the worlds (each read when first run), the method, the spec, the env."""
    from hybridnav.experiments.barn.worlds import load_worlds
    from hybridnav.threads import single_blas_thread, single_numba_thread

    single_blas_thread()
    single_numba_thread()
    worlds = load_worlds(source[0], source[1]) if isinstance(source[0], str) else source
    _JOBS.clear()
    _JOBS.update(method=method, worlds={w.index: w for w in worlds}, spec=spec, env=barn_env_config(),
                 policy=barn_policy(spec, method))  # fmt: skip


def _job(task: tuple[int, int]) -> BarnRecord:
    """One run, on the worker's env of that world (kept for the world's next run; tasks come world by world)."""
    from hybridnav.envs.nav import NavEnv

    world, run = task
    bw = _JOBS["worlds"][world]
    if _JOBS.get("env_of") != world:
        _JOBS["sim"], _JOBS["env_of"] = NavEnv(config=_JOBS["env"], world=bw.world), world
    return run_world(_JOBS["method"], bw, run, _JOBS["spec"], env=_JOBS["sim"], policy=_JOBS["policy"])


def barn_run(
    method: str,
    worlds: Sequence[BarnWorld],
    spec: BarnSpec,
    progress: bool = True,
    on_record: Callable[[BarnRecord], None] | None = None,
    source: tuple[str, tuple[int, ...] | None] | None = None,
) -> tuple[dict[str, Any], list[BarnRecord]]:
    """Every run of ``method`` on ``worlds`` (``spec.runs`` each), on local processes or Ray; the summary
    (:func:`summarize_barn`) and the records in world, run order. ``source``: the path and selection the worlds
    were loaded from, for local workers to read them themselves."""
    from hybridnav.experiments.barn.methods import barn_method

    barn_method(method)  # an unknown name or a wrong policy fails here, not in every worker
    barn_policy(spec, method)
    tasks = [(w.index, r) for w in worlds for r in range(spec.runs)]
    shipped: WorldSource = tuple(worlds)
    workers = spec.workers or min(mp.cpu_count(), 8)
    records: list[BarnRecord] = []
    t0 = time.perf_counter()
    show = _Progress(len(tasks))

    def report(rec: BarnRecord) -> None:
        records.append(rec)
        if on_record is not None:
            on_record(rec)
        if progress:
            show(records)

    if spec.backend.name == "ray":
        _on_ray(tasks, (method, shipped, spec), report, spec.backend.address, spec.workers)
    elif workers <= 1 or len(tasks) == 1:
        _init(method, shipped, spec)
        for t in tasks:
            report(_job(t))
    else:
        on_pool(tasks, _init, (method, source or shipped, spec), _job, report, workers)
    records.sort(key=lambda r: (r.world, r.run))
    return summarize_barn(records, method, spec, time.perf_counter() - t0), records


class _Progress:
    """A progress line (runs, rate, success and score so far, ETA): rewritten in place on a terminal at most every
    0.5 s, a new line every 10 % of the runs otherwise."""

    def __init__(self, total: int) -> None:
        self.total, self.t0, self.shown, self.tty = total, time.perf_counter(), 0.0, sys.stderr.isatty()
        self.step = max(1, total // 10)

    def __call__(self, records: Sequence[BarnRecord]) -> None:
        n, now = len(records), time.perf_counter()
        last = n == self.total
        if self.tty and not last and now - self.shown < 0.5:
            return
        if not self.tty and not last and n % self.step:
            return
        self.shown = now
        elapsed = now - self.t0
        rate = n / elapsed if elapsed > 0 else 0.0
        eta = (self.total - n) / rate if rate > 0 else math.inf
        ok = np.mean([r.success for r in records])
        score = np.mean([r.score for r in records])
        line = f"barn: {n}/{self.total} runs, {rate:.2f} runs/s, success {ok:.2f}, score {score:.3f}, ETA {eta:.0f} s"
        sys.stderr.write(f"\r{line}   " if self.tty else line + "\n")
        if self.tty and last:
            sys.stderr.write("\n")
        sys.stderr.flush()


def on_pool(tasks: Sequence[Any], init: Callable[..., None], initargs: tuple[Any, ...], job: Callable[[Any], Any],
            report: Callable[[Any], None], workers: int) -> None:  # fmt: skip
    """``job(task)`` for every task on ``workers`` spawned processes, each set up once by ``init(*initargs)``;
    ``report`` gets each result as it comes (in the order they finish)."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")  # not fork: numba's thread pool may be running
    with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=ctx, initializer=init, initargs=initargs) as pool:
        pending = {pool.submit(job, t) for t in tasks}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                report(fut.result())


def _ray_job(args: tuple[Any, ...], key: str, task: tuple[int, int]) -> BarnRecord:
    """A Ray task: one run, the worker's state built from ``args`` once per evaluation ``key``."""
    if _JOBS.get("key") != key:
        _init(*args)
        _JOBS["key"] = key
    return _job(task)


def _on_ray(tasks: list[tuple[int, int]], initargs: tuple[Any, ...], report: Callable[[BarnRecord], None],
            address: str | None, workers: int | None) -> None:  # fmt: skip
    from hybridnav.distributed import import_ray, ray_init

    ray = import_ray()
    started = ray_init(address, workers)
    try:
        shared = ray.put(initargs)
        one = ray.remote(num_cpus=1)(_ray_job)
        key = uuid.uuid4().hex  # this evaluation's: a worker that ran another one builds its state again
        refs = [one.remote(shared, key, t) for t in tasks]
        while refs:
            done, refs = ray.wait(refs, num_returns=1)
            report(ray.get(done[0]))
    finally:
        if started:
            ray.shutdown()
