"""Closed-loop evaluation of a navigation method: seeded episodes, in parallel processes, -> records and a summary.

Episode i of an evaluation with seed S is the env's ``reset(seed=S + i)`` (same starts and targets for every
method), with its localization noise drawn from ``default_rng([S, i])``. Metrics (:mod:`hybridnav.eval.stats`):
success / collision / timeout rates, mean episode reward, time to goal, path length, and SPL (success weighted by
path length: ``S_i * l_i / max(p_i, l_i)`` with ``l_i`` the shortest collision-free path from the start to the
reach circle around the target, by A* on the static map).
"""

from __future__ import annotations

import logging
import math
import multiprocessing as mp
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hybridnav.closed_loop import DelayLine, closed_loop_step, start_episode
from hybridnav.conditions import IDEAL, Conditions
from hybridnav.config import WorkerDiedError, to_dict
from hybridnav.distributed import import_ray, ray_init
from hybridnav.envs.nav import NavEnv
from hybridnav.errors import HybridnavError
from hybridnav.eval.spec import RunSpec
from hybridnav.eval.stats import summarize
from hybridnav.navigation.base import Navigator
from hybridnav.navigation.factory import NavigatorOptions, build_navigator, method_spec
from hybridnav.robot import robot_summary

log = logging.getLogger(__name__)


@dataclass
class EpisodeRecord:
    """One evaluated episode (poses in the map frame: x, y m, theta rad)."""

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
    #: the target position the map-based navigators were given (``goal`` + the conditions' target error)
    marked_goal: list[float] = field(default_factory=list)
    #: oscillation of the commanded turn rate: sign changes of w (|w| > 0.05 rad/s) per metre driven, and the mean
    #: |w_t - w_(t-1)| (rad/s) per control period (the paper's Fig. 22-23 concern)
    w_sign_changes_per_m: float = 0.0
    mean_abs_dw_radps: float = 0.0


def shortest_length(env: NavEnv, start: np.ndarray, goal: np.ndarray) -> float:
    """Length (m) of the shortest collision-free path from ``start`` to within the reach radius of ``goal``."""
    return float(env.shortest_paths().to_reach(start, goal, env.config.task.reach_radius_m))


def run_episode(
    env: NavEnv,
    nav: Navigator,
    index: int,
    seed: int,
    keep_trajectory: bool = False,
    conditions: Conditions = IDEAL,
    on_step: Callable[[NavEnv, Navigator, dict[str, Any], Any], None] | None = None,
) -> EpisodeRecord:
    """One closed-loop episode of ``nav`` in ``env`` (reset with ``seed + index``) under ``conditions``; the target
    error comes from its own stream ``default_rng([seed, index, 1])`` and the latency jitter from
    ``default_rng([seed, index, 2])``, so they leave the pose noise unchanged."""
    info = start_episode(
        env,
        nav,
        seed + index,
        np.random.default_rng([seed, index]),
        conditions.target_error,
        np.random.default_rng([seed, index, 1]),
    )
    start = info["pose"].copy()
    goal = info["goal"].copy()
    info_marked = info["marked_goal"]
    first_path_m = float(info.get("shortest_path_m", math.nan))
    traj = [start.tolist()]
    total = 0.0
    modes: dict[str, int] = {}
    terminated = truncated = False
    steps = 0
    length = 0.0
    lat = conditions.latency
    delay = DelayLine(lat, np.random.default_rng([seed, index, 2])) if lat.active else None
    ws: list[float] = []
    while not (terminated or truncated):
        prev = info["pose"]
        st = closed_loop_step(env, nav, info, delay)
        ws.append(st.command.w)
        info, terminated, truncated = st.info, st.terminated, st.truncated
        if on_step is not None:
            on_step(env, nav, info, st)
        modes[st.mode] = modes.get(st.mode, 0) + 1
        total += st.reward
        steps += 1
        length += float(math.hypot(info["pose"][0] - prev[0], info["pose"][1] - prev[1]))
        if keep_trajectory:
            traj.append(info["pose"].tolist())
    # the env has it already when the episode's step limit came from it
    shortest = first_path_m if np.isfinite(first_path_m) else shortest_length(env, start, goal)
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
        marked_goal=[float(v) for v in info_marked],
        **oscillation(np.asarray(ws), length),
    )


def oscillation(w: np.ndarray, length_m: float, dead_band_radps: float = 0.05) -> dict[str, float]:
    """How much a sequence of commanded turn rates ``w`` (rad/s, one per control period) oscillates over a drive of
    ``length_m``: sign changes of w outside the dead band per metre, and the mean absolute change per period."""
    if w.size < 2:
        return {"w_sign_changes_per_m": 0.0, "mean_abs_dw_radps": 0.0}
    signs = np.sign(w[np.abs(w) > dead_band_radps])
    changes = int(np.count_nonzero(np.diff(signs))) if signs.size > 1 else 0
    return {
        "w_sign_changes_per_m": changes / length_m if length_m > 1e-6 else 0.0,
        "mean_abs_dw_radps": float(np.mean(np.abs(np.diff(w)))),
    }


def make_env_and_navigator(
    method: str,
    env_kwargs: Mapping[str, Any],
    options: NavigatorOptions,
    map_dir: str | None = None,
    **env_extra: Any,
) -> tuple[NavEnv, Navigator]:
    """The evaluation env and the ``method`` navigator built for its robot and map; with ``map_dir`` (a folder
    ``hybridnav explore`` wrote) the navigator's map-based halves use that built map
    (:class:`~hybridnav.eval.map_source.MapFrameNavigator`) while the env runs the true world."""
    env = NavEnv(**env_kwargs, **env_extra)
    if map_dir is None:
        nav = build_navigator(method, env.sim.world, env.config.robot_config(), options, map_name=env.config.map)
        return env, nav
    from hybridnav.eval.map_source import MapFrameNavigator, load_built_map

    built = load_built_map(map_dir)
    inner = build_navigator(method, built.world, env.config.robot_config(), options, map_name=env.config.map)
    return env, MapFrameNavigator(inner, built)  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------- parallel runs

_WORKER: dict[str, Any] = {}


def _init_worker(method: str, env_kwargs: dict[str, Any], options: NavigatorOptions, conditions: Conditions) -> None:
    # an initializer that raises makes multiprocessing start a new worker, forever: keep the error for _work
    from hybridnav.threads import single_blas_thread, single_numba_thread

    single_blas_thread()
    single_numba_thread()  # one env per worker: its single frame gains nothing from numba's thread pool
    try:
        _WORKER["env"], _WORKER["nav"] = make_env_and_navigator(method, env_kwargs, options, conditions.map_dir)
        _WORKER["conditions"] = conditions
    except Exception as e:
        _WORKER["error"] = e


def _work(job: tuple[int, int, bool]) -> EpisodeRecord:
    if "error" in _WORKER:
        raise _WORKER["error"]
    index, seed, keep = job
    return run_episode(_WORKER["env"], _WORKER["nav"], index, seed, keep, _WORKER["conditions"], _WORKER.get("on_step"))


def run_parallel(
    jobs: list[tuple[int, int, bool]],
    workers: int,
    initargs: tuple[Any, ...],
    report: Callable[[EpisodeRecord], None],
) -> None:
    """Run ``jobs`` on ``workers`` processes, calling ``report`` as each episode finishes. A worker that dies (a
    pool cannot tell a hang from it otherwise) breaks the pool: the unfinished episodes run once more in a new pool,
    and a second death raises :class:`WorkerDiedError` instead of waiting forever."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # spawn, not fork: a fork after numba's OpenMP thread pool has started can deadlock the children
    ctx = mp.get_context("spawn")
    todo = list(jobs)
    for attempt in range(2):
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=initargs) as pool:
            pending = {pool.submit(_work, job): job for job in todo}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        job = pending.pop(fut)
                        report(fut.result())
                        todo.remove(job)
                return
            except BrokenProcessPool:
                if attempt == 1:
                    raise WorkerDiedError(
                        f"a worker process died twice while running episodes ({len(todo)} left, e.g. seed offset "
                        f"{todo[0][0]}); it may have been killed for memory: rerun with fewer --workers"
                    ) from None
                log.warning("a worker process died; running the %d unfinished episodes again", len(todo))


#: what one episode worker declares to Ray (bytes): an env, a navigator and their compiled kernels (about 200 MB
#: resident here) with room for a detector
EPISODE_WORKER_MEMORY = 768 * 2**20


def run_ray(
    jobs: list[tuple[int, int, bool]],
    initargs: tuple[Any, ...],
    report: Callable[[EpisodeRecord], None],
    address: str | None = None,
    workers: int | None = None,
) -> None:
    """Run ``jobs`` on Ray actors (one CPU each, each with its own env and navigator, as a pool worker), calling
    ``report`` as each episode finishes. An episode that raises reaches the caller as the same error (the
    project's) or a :class:`WorkerDiedError` naming it; an actor that dies is a :class:`WorkerDiedError`."""
    ray = import_ray()
    from ray.exceptions import RayActorError, RayTaskError
    from ray.util import ActorPool

    started = ray_init(address, workers)
    actors: list[Any] = []
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n = max(1, min(len(jobs), workers or cpus, cpus))
        actor_cls = ray.remote(num_cpus=1, memory=EPISODE_WORKER_MEMORY)(_RayEpisodes)
        actors = [actor_cls.remote(*initargs) for _ in range(n)]
        pool = ActorPool(actors)
        for rec in pool.map_unordered(lambda a, job: a.run.remote(job), jobs):
            report(rec)
    except RayTaskError as e:
        cause = e.cause
        if isinstance(cause, HybridnavError):
            raise cause from None
        raise WorkerDiedError(f"an episode failed on Ray: {type(cause).__name__}: {cause}") from None
    except RayActorError as e:
        raise WorkerDiedError(f"a Ray worker died while running episodes ({e.__class__.__name__}); it may have "
                              "been killed for memory: rerun with fewer workers per node") from None  # fmt: skip
    finally:
        for a in actors:
            ray.kill(a)
        if started:
            ray.shutdown()


class _RayEpisodes:
    """A Ray actor holding one env and navigator (as a pool worker does), running episodes on request."""

    def __init__(self, *initargs: Any) -> None:
        from hybridnav.threads import single_blas_thread

        single_blas_thread()
        _init_worker(*initargs)

    def run(self, job: tuple[int, int, bool]) -> EpisodeRecord:
        return _work(job)


def evaluate(
    run: RunSpec,
    progress: bool = True,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    on_step: Callable[[NavEnv, Navigator, dict[str, Any], Any], None] | None = None,
) -> tuple[dict[str, Any], list[EpisodeRecord]]:
    """Run the seeded episodes of ``run``; returns the summary (the evaluate JSON) and the per-episode records.

    ``on_episode`` is called with each record as it finishes (in the order they finish), e.g. to write it at once;
    ``on_step(env, navigator, info, step)`` after every control step (a live view: the episodes then run one at a
    time, in this process). The same seeds give the same episodes on every backend."""
    method, map_name, episodes, seed, backend = run.method, run.map, run.episodes, run.seed, run.backend
    opts, kw, conditions = run.options, dict(run.env), run.conditions
    workers = run.workers if run.workers is not None else min(mp.cpu_count(), 8)
    parallel = workers > 1 or backend.name == "ray"
    if parallel and opts.detector_threads is None and "detector_threads" in method_spec(method).reads:
        # one onnxruntime thread per worker process: no oversubscription
        opts = replace(opts, detector_threads=1)
    # fail here, in the parent, on a bad configuration, method or policy (a failing pool initializer restarts forever)
    probe_env, _ = make_env_and_navigator(method, kw, opts, conditions.map_dir)
    robot = robot_summary(probe_env.config.robot_config())
    jobs = [(i, seed, i < run.keep_trajectories) for i in range(episodes)]
    t0 = time.perf_counter()
    records: list[EpisodeRecord] = []

    def report(rec: EpisodeRecord) -> None:
        records.append(rec)
        if on_episode is not None:
            on_episode(rec)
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

    if on_step is not None:
        workers = 1
    if backend.name == "ray" and on_step is None:
        # Ray: every CPU of the cluster unless the run names its workers
        run_ray(jobs, (method, kw, opts, conditions), report, backend.address, run.workers)
    elif workers <= 1:
        import numba

        threads = numba.get_num_threads()  # this process's setting again afterwards
        try:
            _init_worker(method, kw, opts, conditions)
            _WORKER["on_step"] = on_step
            for job in jobs:
                report(_work(job))
        finally:
            numba.set_num_threads(threads)
    else:
        run_parallel(jobs, workers, (method, kw, opts, conditions), report)
    if progress:
        print(file=sys.stderr)
    records.sort(key=lambda r: r.index)
    summary = summarize(
        method,
        map_name,
        records,
        {
            "seed": seed,
            "robot": robot,
            "pose_source": opts.pose,
            "wall_s": time.perf_counter() - t0,
            "env": kw,
            "localization": _pose_params(opts.pose),
            "options": to_dict(opts),
            "conditions": to_dict(conditions),
        },
    )
    return summary, records


def _pose_params(pose: str) -> dict[str, Any]:
    from hybridnav.planning.localization import pose_source_params

    return pose_source_params(pose)
