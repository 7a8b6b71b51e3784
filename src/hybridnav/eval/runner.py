"""Closed-loop evaluation of a navigation method: seeded episodes, in parallel processes, -> records and a summary.

Episode i of an evaluation with seed S is the env's ``reset(seed=S + i)`` (same starts and targets for every
method), with its localization noise drawn from ``default_rng([S, i])``. Metrics (:mod:`hybridnav.eval.stats`):
success / collision / timeout rates, mean episode reward, time to goal, path length, and SPL (success weighted by
path length: ``S_i * l_i / max(p_i, l_i)`` with ``l_i`` the shortest collision-free path from the start to the
reach circle around the target, by A* on the static map).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from hybridnav.conditions import Conditions
from hybridnav.config import WorkerDiedError, to_dict
from hybridnav.distributed import import_ray, ray_init
from hybridnav.envs.config import EnvConfig
from hybridnav.envs.nav import NavEnv
from hybridnav.errors import HybridnavError
from hybridnav.eval.episode import EpisodeRecord, EpisodeRun, oscillation, run_episode, shortest_length
from hybridnav.eval.spec import RunSpec
from hybridnav.eval.stats import summarize
from hybridnav.navigation.base import Navigator
from hybridnav.navigation.factory import NavigatorOptions, build_navigator, method_spec
from hybridnav.robot import robot_summary

log = logging.getLogger(__name__)

#: the episode's pieces, importable from here as before
__all__ = [
    "EpisodePool",
    "EpisodeRecord",
    "EpisodeRun",
    "evaluate",
    "make_env_and_navigator",
    "oscillation",
    "run_episode",
    "run_parallel",
    "run_ray",
    "shared_pool",
    "shortest_length",
]  # fmt: skip


def make_env_and_navigator(
    method: str,
    env_config: EnvConfig,
    options: NavigatorOptions,
    map_dir: str | None = None,
    render_mode: str | None = None,
) -> tuple[NavEnv, Navigator]:
    """The evaluation env and the ``method`` navigator built for its robot and map; with ``map_dir`` (a folder
    ``hybridnav explore`` wrote) the navigator's map-based halves use that built map
    (:class:`~hybridnav.navigation.map_frame.MapFrameNavigator`) while the env runs the true world."""
    env = NavEnv(config=env_config, render_mode=render_mode)
    if map_dir is None:
        nav = build_navigator(method, env.sim.world, env.config.robot_config(), options, map_name=env.config.map)
        return env, nav
    from hybridnav.navigation.map_frame import MapFrameNavigator
    from hybridnav.world.built import load_built_map

    built = load_built_map(map_dir)
    inner = build_navigator(method, built.world, env.config.robot_config(), options, map_name=env.config.map)
    return env, MapFrameNavigator(inner, built)  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------- parallel runs

_WORKER: dict[str, Any] = {}


def _init_worker(
    method: str, env_config: EnvConfig, options: NavigatorOptions, conditions: Conditions, lockstep: int = 1
) -> None:
    # an initializer that raises makes multiprocessing start a new worker, forever: keep the error for _work
    from hybridnav.threads import single_blas_thread, single_numba_thread

    single_blas_thread()
    single_numba_thread()  # one env per worker: its single frame gains nothing from numba's thread pool
    _WORKER.clear()
    try:
        _WORKER["env"], _WORKER["nav"] = make_env_and_navigator(method, env_config, options, conditions.map_dir)
        _WORKER["conditions"] = conditions
        if lockstep > 1:
            from hybridnav.eval.lockstep import Lockstep

            first = [(_WORKER["env"], _WORKER["nav"])]

            def make() -> tuple[NavEnv, Navigator]:
                return first.pop() if first else make_env_and_navigator(method, env_config, options, conditions.map_dir)

            _WORKER["lockstep"] = Lockstep(make, conditions, lockstep)
    except Exception as e:
        _WORKER["error"] = e


def _work(job: tuple[int, int, bool]) -> EpisodeRecord:
    if "error" in _WORKER:
        raise _WORKER["error"]
    index, seed, keep = job
    return run_episode(_WORKER["env"], _WORKER["nav"], index, seed, keep, _WORKER["conditions"], _WORKER.get("on_step"))


def _work_chunk(jobs: list[tuple[int, int, bool]]) -> list[EpisodeRecord]:
    """The episodes ``jobs``: in lockstep where the worker has it, else one at a time."""
    if "error" in _WORKER:
        raise _WORKER["error"]
    if "lockstep" not in _WORKER or len(jobs) < 2:
        return [_work(job) for job in jobs]
    out: list[EpisodeRecord] = []
    _WORKER["lockstep"].run(jobs, out.append)
    return out


def _chunks(jobs: list[tuple[int, int, bool]], size: int) -> list[list[tuple[int, int, bool]]]:
    return [jobs[i : i + size] for i in range(0, len(jobs), size)]


def _work_keyed(key: int, initargs: tuple[Any, ...], chunk: list[tuple[int, int, bool]]) -> list[EpisodeRecord]:
    """A pool task: the episodes ``chunk`` of the evaluation ``key``, whose env and navigator this worker builds
    from ``initargs`` when its last task was another evaluation's."""
    if _WORKER.get("key") != key:
        _init_worker(*initargs)
        _WORKER["key"] = key
    return _work_chunk(chunk)


class EpisodePool:
    """Worker processes kept from one evaluation to the next (a benchmark's cells, an experiment's sweep), so
    that each evaluation does not start its own (about 2.5 s here: the interpreter, the imports, the kernels
    loaded). A worker builds the env and navigator of the evaluation its task belongs to, once per evaluation.

    A worker that dies (a pool cannot tell a hang from it otherwise) breaks the pool: the unfinished episodes run
    once more in a new pool, and a second death raises :class:`WorkerDiedError` instead of waiting forever."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool: Any = None
        self._key = 0

    def __enter__(self) -> EpisodePool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def _executor(self) -> Any:
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            # spawn, not fork: a fork after numba's OpenMP thread pool has started can deadlock the children
            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"))
        return self._pool

    def run(
        self,
        jobs: list[tuple[int, int, bool]],
        initargs: tuple[Any, ...],
        report: Callable[[EpisodeRecord], None],
        lockstep: int = 1,
    ) -> None:
        """Run ``jobs`` (``lockstep`` episodes at a time in each worker), calling ``report`` as each episode (or
        lockstep group) finishes; ``initargs`` build a worker's env and navigator (see :func:`_init_worker`)."""
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        self._key += 1
        args: tuple[Any, ...] = (*initargs, lockstep)
        todo = _chunks(list(jobs), lockstep)
        for attempt in range(2):
            pool = self._executor()
            pending = {pool.submit(_work_keyed, self._key, args, chunk): chunk for chunk in todo}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        chunk = pending.pop(fut)
                        for rec in fut.result():
                            report(rec)
                        todo.remove(chunk)
                return
            except BrokenProcessPool:
                pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None  # broken: a new one next
                if attempt == 1:
                    left = sum(len(c) for c in todo)
                    raise WorkerDiedError(
                        f"a worker process died twice while running episodes ({left} left, e.g. seed offset "
                        f"{todo[0][0][0]}); it may have been killed for memory: rerun with fewer --workers"
                    ) from None
                log.warning("a worker process died; running the %d unfinished episodes again", sum(map(len, todo)))
            except BaseException:
                for fut in pending:
                    fut.cancel()
                raise


def shared_pool(workers: int | None, backend: Any) -> EpisodePool | contextlib.nullcontext[None]:
    """A context with the :class:`EpisodePool` that a run of several evaluations on this machine shares (None
    where the evaluations run in this process or on Ray)."""
    n = workers if workers is not None else min(mp.cpu_count(), 8)
    if (backend is not None and backend.name != "local") or n <= 1:
        return contextlib.nullcontext()
    return EpisodePool(n)


def run_parallel(
    jobs: list[tuple[int, int, bool]],
    workers: int,
    initargs: tuple[Any, ...],
    report: Callable[[EpisodeRecord], None],
    lockstep: int = 1,
) -> None:
    """Run ``jobs`` on a pool of ``workers`` processes of its own (see :class:`EpisodePool`)."""
    with EpisodePool(workers) as pool:
        pool.run(jobs, initargs, report, lockstep)


#: what one episode worker declares to Ray (bytes): an env, a navigator and their compiled kernels (about 200 MB
#: resident here) with room for a detector
EPISODE_WORKER_MEMORY = 768 * 2**20
#: and each further lockstep slot (an env and a navigator; the detector's network is shared)
LOCKSTEP_SLOT_MEMORY = 24 * 2**20


def run_ray(
    jobs: list[tuple[int, int, bool]],
    initargs: tuple[Any, ...],
    report: Callable[[EpisodeRecord], None],
    address: str | None = None,
    workers: int | None = None,
    lockstep: int = 1,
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
        chunks = _chunks(list(jobs), lockstep)
        n = max(1, min(len(chunks), workers or cpus, cpus))
        memory = EPISODE_WORKER_MEMORY + (lockstep - 1) * LOCKSTEP_SLOT_MEMORY
        actor_cls = ray.remote(num_cpus=1, memory=memory)(_RayEpisodes)
        actors = [actor_cls.remote(*initargs, lockstep) for _ in range(n)]
        pool = ActorPool(actors)
        for recs in pool.map_unordered(lambda a, chunk: a.run.remote(chunk), chunks):
            for rec in recs:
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

    def run(self, jobs: list[tuple[int, int, bool]]) -> list[EpisodeRecord]:
        return _work_chunk(jobs)


def _reporter(
    what: str, episodes: int, records: list[EpisodeRecord], on_episode: Callable[[EpisodeRecord], None] | None,
    progress: bool,
) -> Callable[[EpisodeRecord], None]:  # fmt: skip
    """What takes each finished record: kept in ``records``, handed to ``on_episode``, and with ``progress`` a line
    on stderr (episodes done, success so far, rate, ETA)."""
    t0 = time.perf_counter()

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
            f"\r{what}: {done}/{episodes} episodes, success {sr:.3f}, {done / el:.2f} episodes/s, ETA {eta:4.0f} s",
            end="",
            file=sys.stderr,
            flush=True,
        )

    return report


def _run_here(
    jobs: list[tuple[int, int, bool]], setup: tuple[str, EnvConfig, Any, Any],
    report: Callable[[EpisodeRecord], None], lockstep: int, on_step: Any,
) -> None:  # fmt: skip
    """The episodes on this process (one worker, or a live view's ``on_step`` hook), numba's threads as before."""
    import numba

    threads = numba.get_num_threads()  # this process's setting again afterwards
    try:
        _init_worker(*setup, lockstep)
        _WORKER["on_step"] = on_step
        if "lockstep" in _WORKER and "error" not in _WORKER:
            _WORKER["lockstep"].run(jobs, report)
        else:
            for job in jobs:
                report(_work(job))
    finally:
        numba.set_num_threads(threads)
        _WORKER.clear()


def evaluate(
    run: RunSpec,
    progress: bool = True,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    on_step: Callable[[NavEnv, Navigator, dict[str, Any], Any], None] | None = None,
    pool: EpisodePool | None = None,
) -> tuple[dict[str, Any], list[EpisodeRecord]]:
    """Run the seeded episodes of ``run``; returns the summary (the evaluate JSON) and the per-episode records.

    ``on_episode`` is called with each record as it finishes (in the order they finish), e.g. to write it at once;
    ``on_step(env, navigator, info, step)`` after every control step (a live view: the episodes then run one at a
    time, in this process). ``pool``: worker processes to run on (kept across evaluations; its size is then the
    run's workers), else the run starts its own. The same seeds give the same episodes on every backend."""
    method, map_name, episodes, seed, backend = run.method, run.map, run.episodes, run.seed, run.backend
    opts, kw, conditions = run.options, run.env, run.conditions
    workers = run.workers if run.workers is not None else min(mp.cpu_count(), 8)
    if pool is not None and backend.name == "local":
        workers = pool.workers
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
    report = _reporter(f"{method} on {map_name}", episodes, records, on_episode, progress)
    if on_step is not None:
        workers = 1
    lockstep = 1 if on_step is not None else backend.lockstep  # a live view: one episode at a time
    if backend.name == "ray" and on_step is None:
        # Ray: every CPU of the cluster unless the run names its workers
        run_ray(jobs, (method, kw, opts, conditions), report, backend.address, run.workers, lockstep)
    elif workers <= 1:
        _run_here(jobs, (method, kw, opts, conditions), report, lockstep, on_step)
    elif pool is not None and backend.name == "local":
        pool.run(jobs, (method, kw, opts, conditions), report, lockstep)
    else:
        run_parallel(jobs, workers, (method, kw, opts, conditions), report, lockstep)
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
            "env": to_dict(kw),
            "localization": _pose_params(opts.pose),
            "options": to_dict(opts),
            "conditions": to_dict(conditions),
        },
    )
    return summary, records


def _pose_params(pose: str) -> dict[str, Any]:
    from hybridnav.planning.localization import pose_source_params

    return pose_source_params(pose)
