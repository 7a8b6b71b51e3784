"""Training the BARN policy (:mod:`~hybridnav.experiments.barn.learned`): ``hybridnav barn train``.

DAgger (Ross et al. 2011) with the classical navigator as the expert, on the worlds other than the 50 test worlds:
iteration 0 drives the expert (with action noise, so the data shows it recovering); each later iteration drives the
current policy (the expert in a share ``beta**it`` of the runs) while the expert runs beside it as a shadow, keeping
its own costmap from the same scans and odometry, and labels every step with what it would command there. The actor
is fitted on all the labels so far (MSE, Adam) after each iteration; the policy with the highest success of its own
runs (score to break ties) is kept. Every iteration writes the checkpoint (the data set, the weights, the figures)
atomically, and a run continues from it.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import pathlib
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.experiments.barn.learned import (
    GOAL_CAP_M,
    OBS_DIM,
    OBSERVATION,
    RANGE_CAP_M,
    SECTORS,
    action_twist,
    barn_features,
    expert_label,
    policy_twist,
)
from hybridnav.planning.localization import OdometryPose
from hybridnav.policy import NumpyPolicy
from hybridnav.types import Pose2D


@dataclass(frozen=True)
class BarnTrainSpec:
    """A BARN DAgger run: iterations, runs per iteration, the expert, the actor's fit."""

    iterations: int = 8
    #: runs per iteration, on training worlds drawn without replacement (all of them if fewer)
    runs_per_iteration: int = 200
    #: the shadow expert (a BARN classical method)
    expert: str = "navigation"
    #: the share of runs the expert drives is beta ** iteration
    beta: float = 0.3
    #: the std of the noise added to the expert's normalized action when it drives
    noise: float = 0.1
    #: a training run ends after this (s): a policy that stalls teaches little after it
    run_limit_s: float = 40.0
    hidden: tuple[int, ...] = (256, 256)
    learning_rate: float = 1e-3
    updates: int = 5000
    batch_size: int = 512
    seed: int = 0
    odometry_slip: float = 0.02
    workers: int | None = None

    def __post_init__(self) -> None:
        from hybridnav.config import unknown_name_message
        from hybridnav.experiments.barn.methods import BARN_METHODS

        if self.expert not in BARN_METHODS:
            raise ConfigError(unknown_name_message("barn train: expert", self.expert, BARN_METHODS))
        for name in ("iterations", "runs_per_iteration", "updates", "batch_size"):
            if getattr(self, name) < 1:
                raise ConfigError(f"barn train: {name} must be >= 1, got {getattr(self, name)}")
        for name in ("beta", "noise", "run_limit_s", "learning_rate", "odometry_slip"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"barn train: {name} must be a finite number >= 0, got {v}")


@dataclass(frozen=True)
class Rollout:
    """One training run: the observations and the expert's labels of every step, who drove, the outcome."""

    world: int
    expert_drove: bool
    obs: np.ndarray
    labels: np.ndarray
    success: bool
    collided: bool
    score: float
    time_s: float


def rollout(bw: Any, run: int, policy: NumpyPolicy | None, expert_drives: bool, spec: BarnTrainSpec,
            env: Any) -> Rollout:  # fmt: skip
    """One run on the BARN world ``bw`` in ``env`` (a NavEnv of it): the expert labels every step; it drives (with
    noise) when ``expert_drives`` or there is no policy, else the policy does."""
    from hybridnav.closed_loop import command_action, observation
    from hybridnav.experiments.barn.methods import BARN_METHODS
    from hybridnav.experiments.barn.protocol import GOAL, START, RunClock, run_score
    from hybridnav.navigation.mapless import blank_world

    cfg = env.config
    seeds = np.random.SeedSequence([spec.seed, 7_919, bw.index, run]).spawn(3)
    _, info = env.reset(seed=int(seeds[0].generate_state(1)[0]), options={"start": START, "goal": GOAL})
    robot = cfg.robot_config()
    odometry = OdometryPose(spec.odometry_slip, spec.odometry_slip)
    expert = BARN_METHODS[spec.expert](robot, blank_world(bw.world.bounds), odometry)
    expert.reset(GOAL, expert.world, np.random.default_rng(seeds[1]), start=Pose2D(*START))
    noise = np.random.default_rng(seeds[2])
    limits = expert.limits
    clock = RunClock(cfg.dt_s)
    obs_rows: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    outcome = None
    max_steps = int(spec.run_limit_s / cfg.dt_s)
    drive_expert = expert_drives or policy is None
    for _ in range(max_steps):
        sensed = observation(env, info)
        cmd = expert.act(sensed)
        pose = expert.pose_estimate
        assert pose is not None
        feats = barn_features(sensed.scan, pose, sensed.velocity, GOAL, limits)
        label = expert_label(cmd, limits)
        obs_rows.append(feats)
        labels.append(label)
        if drive_expert:
            drive = action_twist(np.clip(label + noise.normal(0.0, spec.noise, 2), -1.0, 1.0), limits)
        else:
            assert policy is not None
            drive = policy_twist(policy, feats, limits)
        _, _, term, trunc, info = env.step(command_action(env, cfg.robot.clamp(drive)))
        outcome = clock.after_step(info, term or trunc)
        if outcome is not None:
            break
    success = outcome == "success"
    return Rollout(
        world=bw.index, expert_drove=drive_expert, obs=np.asarray(obs_rows, dtype=np.float32),
        labels=np.asarray(labels, dtype=np.float32), success=success, collided=outcome == "collision",
        score=run_score(success, clock.elapsed_s, bw.optimal_time_s), time_s=clock.elapsed_s,
    )  # fmt: skip


_WORKER: dict[str, Any] = {}


def _worker_init(source: str, indices: tuple[int, ...], spec: BarnTrainSpec, policy: NumpyPolicy | None) -> None:
    from hybridnav.experiments.barn.run import barn_env_config
    from hybridnav.experiments.barn.worlds import load_worlds
    from hybridnav.threads import single_blas_thread, single_numba_thread

    single_blas_thread()
    single_numba_thread()
    _WORKER.clear()
    _WORKER.update(worlds={w.index: w for w in load_worlds(source, indices)}, spec=spec, policy=policy,
                   env=barn_env_config())  # fmt: skip


def _worker_job(task: tuple[int, int, bool]) -> Rollout:
    from hybridnav.envs.nav import NavEnv

    world, run, expert_drives = task
    bw = _WORKER["worlds"][world]
    env = NavEnv(config=_WORKER["env"], world=bw.world)
    return rollout(bw, run, _WORKER["policy"], expert_drives, _WORKER["spec"], env)


def _run_tasks(source: str, indices: tuple[int, ...], spec: BarnTrainSpec, policy: NumpyPolicy | None,
               tasks: list[tuple[int, int, bool]], on_done: Callable[[int], None]) -> list[Rollout]:  # fmt: skip
    """The iteration's runs, in task order (world order: a world runs once per iteration)."""
    from hybridnav.experiments.barn.run import on_pool

    out: list[Rollout] = []

    def report(r: Rollout) -> None:
        out.append(r)
        on_done(len(out))

    workers = spec.workers or min(mp.cpu_count(), 8)
    if workers <= 1:
        _worker_init(source, indices, spec, policy)
        for t in tasks:
            report(_worker_job(t))
    else:
        on_pool(tasks, _worker_init, (source, indices, spec, policy), _worker_job, report, workers)
    order = {t[0]: k for k, t in enumerate(tasks)}
    return sorted(out, key=lambda r: order[r.world])


CHECKPOINT = "barn_dagger.npz"
POLICY_FILE = "barn_policy.npz"


def barn_dagger(source: str, train_worlds: Sequence[int], spec: BarnTrainSpec, out: pathlib.Path,
                resume: bool = False, say: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Train a BARN policy by DAgger (module docstring) on the worlds ``train_worlds`` of ``source`` (the BARN
    ``.tar.xz`` or folder); write ``out/barn_policy.npz`` (the best iteration's), ``out/barn_dagger.npz`` (the
    checkpoint, each iteration), ``out/training.json`` / ``.md`` / ``.png``. With ``resume``, continue from the
    checkpoint. Returns the training record."""
    from hybridnav.io import atomic_savez, atomic_write_text
    from hybridnav.learning.dagger import ActorFit

    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    out.mkdir(parents=True, exist_ok=True)
    indices = tuple(sorted(int(i) for i in train_worlds))
    if not indices:
        raise ConfigError("barn train: no training worlds selected")
    sizes = [OBS_DIM, *spec.hidden, 2]
    actor = ActorFit(sizes, spec.learning_rate, spec.seed)
    data_o = np.zeros((0, OBS_DIM), dtype=np.float32)
    data_a = np.zeros((0, 2), dtype=np.float32)
    history: list[dict[str, Any]] = []
    start_it = 0
    best: tuple[float, float, int] | None = None  # (own-run success, score, iteration) of the policy kept
    ck = out / CHECKPOINT
    if resume and ck.exists():
        data_o, data_a, params, history = _load_checkpoint(ck, sizes)
        actor.set_params(params)
        start_it = len(history)
        best = _best(history)
        say(f"barn train: resumed at iteration {start_it} ({len(data_o)} labelled steps)")
    rng = np.random.default_rng([spec.seed, 31])
    for it in range(start_it):  # the draws of the iterations done, so a resumed run goes on as an unbroken one
        _tasks(rng, indices, spec, it)
    t_start = time.perf_counter()
    for it in range(start_it, spec.iterations):
        t0 = time.perf_counter()
        tasks, beta = _tasks(rng, indices, spec, it)
        policy = None if it == 0 else actor.policy({})

        def progress(n: int, total: int = len(tasks), t0: float = t0, it: int = it) -> None:
            if n % max(1, total // 4) == 0 or n == total:
                rate = n / max(time.perf_counter() - t0, 1e-9)
                say(f"barn train: iteration {it}: {n}/{total} runs, {rate:.2f} runs/s, "
                    f"ETA {(total - n) / max(rate, 1e-9):.0f} s")  # fmt: skip

        runs = _run_tasks(source, indices, spec, policy, tasks, progress)
        t_roll = time.perf_counter() - t0
        data_o = np.concatenate([data_o, *[r.obs for r in runs]])
        data_a = np.concatenate([data_a, *[r.labels for r in runs]])
        own = [r for r in runs if not r.expert_drove]
        fit_rng = np.random.default_rng([spec.seed, 97, it])
        loss = actor.fit(data_o, data_a, spec.updates, spec.batch_size, fit_rng)
        entry = _entry(it, beta, runs, len(data_o), loss, t_roll, time.perf_counter() - t0)
        history.append(entry)
        own_success = f"{entry['policy_success']:.3f}" if own else "-"
        eta = (time.perf_counter() - t_start) / (it + 1 - start_it) * (spec.iterations - it - 1)
        say(
            f"barn train: iteration {it} done: {len(data_o)} labels, loss {loss:.4f}, policy success {own_success}, "
            f"{entry['wall_s']} s; ETA {eta:.0f} s"
        )
        # the policy that drove this iteration's runs is the previous fit's: keep it if it is the best so far
        if own and _best(history) != best:
            best = _best(history)
            assert policy is not None
            _save_policy(policy, out / POLICY_FILE, spec, indices, it - 1, entry)
        done = {"spec": asdict(spec), "train_worlds": list(indices), "history": history}
        arrays: dict[str, Any] = {"obs": data_o, "act": data_a}
        arrays |= actor.arrays()
        arrays["record"] = np.frombuffer(json.dumps(done).encode(), dtype=np.uint8)
        atomic_savez(ck, **arrays)
    if best is None:  # no policy runs yet (one iteration): the last fit
        _save_policy(actor.policy({}), out / POLICY_FILE, spec, indices, spec.iterations - 1, history[-1])
    record: dict[str, Any] = {"spec": asdict(spec), "train_worlds": list(indices), "history": history,
                              "kept_iteration": best[2] - 1 if best else spec.iterations - 1}  # fmt: skip
    atomic_write_text(out / "training.json", json.dumps(record, indent=1) + "\n")
    atomic_write_text(out / "training.md", _training_md(record))
    _training_png(record, out / "training.png")
    return record


def _tasks(rng: np.random.Generator, indices: tuple[int, ...], spec: BarnTrainSpec,
           it: int) -> tuple[list[tuple[int, int, bool]], float]:  # fmt: skip
    """Iteration ``it``'s runs (world, run, whether the expert drives), in world order, and its beta."""
    picks = rng.choice(len(indices), size=min(spec.runs_per_iteration, len(indices)), replace=False)
    beta = 1.0 if it == 0 else spec.beta**it
    by_expert = rng.random(len(picks)) < beta
    tasks = [(indices[int(p)], it, bool(e)) for p, e in zip(picks, by_expert, strict=True)]
    return sorted(tasks, key=lambda t: t[0]), beta


def _load_checkpoint(ck: pathlib.Path, sizes: list[int]) -> tuple[np.ndarray, np.ndarray, list[Any], list[Any]]:
    """A checkpoint's labels, actions, weights and history; one that does not fit ``sizes`` is a CheckpointError."""
    from hybridnav.io import read_npz
    from hybridnav.learning.checkpoint import CheckpointError

    z = read_npz(ck, "BARN training checkpoint", CheckpointError)
    try:
        import jax.numpy as jnp

        data_o, data_a = np.asarray(z["obs"], np.float32), np.asarray(z["act"], np.float32)
        params = [(jnp.asarray(z[f"W{i}"]), jnp.asarray(z[f"b{i}"])) for i in range(len(sizes) - 1)]
        record = json.loads(bytes(z["record"]).decode())
        if data_o.shape[1:] != (OBS_DIM,) or any(
            w.shape != (a, b) for (w, _), a, b in zip(params, sizes[:-1], sizes[1:], strict=True)
        ):
            raise ValueError(f"observations {data_o.shape[1:]}, weights {[w.shape for w, _ in params]}")
        history = list(record["history"])
    except (KeyError, ValueError, TypeError) as e:
        raise CheckpointError(
            f"{ck}: does not fit this run ({e}); resume with the settings it was started with, or start again "
            "in another folder"
        ) from e
    return data_o, data_a, params, history


def _entry(it: int, beta: float, runs: Sequence[Rollout], labels: int, loss: float, roll_s: float,
           wall_s: float) -> dict[str, Any]:  # fmt: skip
    """An iteration's record: the figures of the runs the previous fit drove (iteration 0: the expert's)."""
    own = [r for r in runs if not r.expert_drove]
    by_expert = [r for r in runs if r.expert_drove]

    def mean(rs: Sequence[Rollout], what: str) -> float | None:
        return float(np.mean([getattr(r, what) for r in rs])) if rs else None

    return {
        "iteration": it, "beta": beta, "runs": len(runs), "policy_runs": len(own),
        "policy_success": mean(own, "success"), "policy_collision": mean(own, "collided"),
        "policy_score": mean(own, "score"), "expert_success": mean(by_expert, "success"),
        "labelled_steps": labels, "loss": loss, "rollout_s": round(roll_s, 1), "wall_s": round(wall_s, 1),
    }  # fmt: skip


def _best(history: Sequence[dict[str, Any]]) -> tuple[float, float, int] | None:
    """The (own-run success, score, iteration) of the best iteration the policy drove; None before any."""
    keys = [(float(h["policy_success"]), float(h["policy_score"]), int(h["iteration"]))
            for h in history if h["policy_runs"]]  # fmt: skip
    return max(keys) if keys else None


def _save_policy(policy: NumpyPolicy, path: pathlib.Path, spec: BarnTrainSpec, worlds: tuple[int, ...],
                 fitted_at: int, entry: dict[str, Any]) -> None:  # fmt: skip
    meta = {
        "method": "barn_dagger", "observation": OBSERVATION, "robot": "jackal", "sectors": SECTORS,
        "range_cap_m": RANGE_CAP_M, "goal_cap_m": GOAL_CAP_M, "expert": spec.expert,
        "fitted_after_iteration": fitted_at, "train_worlds": len(worlds),
        "own_runs_success": entry.get("policy_success"), "seed": spec.seed,
    }  # fmt: skip
    NumpyPolicy(policy.weights, meta).save(path)


def _training_md(record: dict[str, Any]) -> str:
    lines = ["# BARN policy training (DAgger)", "",
             f"{len(record['train_worlds'])} training worlds; the policy kept: fitted after iteration "
             f"{record['kept_iteration']}.", "",
             "| iteration | beta | runs | policy runs | policy success | policy collision | policy score | "
             "labels | loss | wall s |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip

    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)

    for h in record["history"]:
        lines.append(
            f"| {h['iteration']} | {h['beta']:.3f} | {h['runs']} | {h['policy_runs']} | {f(h['policy_success'])} | "
            f"{f(h['policy_collision'])} | {f(h['policy_score'])} | {h['labelled_steps']} | {h['loss']:.4f} | "
            f"{h['wall_s']} |"
        )
    return "\n".join(lines) + "\n"


def _training_png(record: dict[str, Any], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.eval.plots import save_figure

    hist = [h for h in record["history"] if h["policy_runs"]]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    if hist:
        its = [h["iteration"] for h in hist]
        ax.plot(its, [h["policy_success"] for h in hist], "o-", label="success")
        ax.plot(its, [h["policy_score"] for h in hist], "s-", label="score")
        ax.plot(its, [h["policy_collision"] for h in hist], "^-", label="collision")
    ax.set_xlabel("DAgger iteration (its runs drive the previous fit)")
    ax.set_ylim(0, 1)
    ax.legend()
    ax.set_title("BARN policy on its own training runs")
    save_figure(fig, path)
    plt.close(fig)
