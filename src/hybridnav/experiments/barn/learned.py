"""The paper's method carried over to BARN: a learned policy on [goal direction and distance, LiDAR] in place of
[target column, LiDAR], and the hybrid switch, the policy driving while the goal is in the LiDAR's line of sight
(the analog of the camera seeing the target), the mapless classical navigator otherwise.

The observation (:func:`barn_features`, 4 + :data:`SECTORS` entries, each in [-1, 1]): the goal's bearing in the
robot frame / pi, its distance / :data:`GOAL_CAP_M` (capped at 1), the measured v and w over the robot's limits, and
the LiDAR as :data:`SECTORS` sectors of equal width over the scan, each the nearest return in it, capped at
:data:`RANGE_CAP_M` and divided by it (no return: 1). The goal comes from the pose estimate (the wheel odometry, as the
classical navigator's), never from the true pose. The action is (v / max v, w / max w) in [-1, 1].

Training (:func:`barn_dagger`, ``hybridnav barn train``) is DAgger (Ross et al. 2011) with the classical navigator as
the expert, on the worlds other than the 50 test worlds: iteration 0 drives the expert (with action noise, so the
data shows it recovering); each later iteration drives the current policy (the expert in a share ``beta**it`` of the
runs) while the expert runs beside it as a shadow, keeping its own costmap from the same scans and odometry, and
labels every step with what it would command there. The actor is fitted on all the labels so far (MSE, Adam) after
each iteration; the policy with the highest success of its own runs (score to break ties) is kept. Every iteration
writes the checkpoint (the data set, the weights, the figures) atomically, and a run continues from it.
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
from hybridnav.navigation.classical import ClassicalNavigator
from hybridnav.planning.localization import OdometryPose
from hybridnav.policy import NumpyPolicy
from hybridnav.robot import RobotConfig
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist
from hybridnav.world.maps import WorldMap

#: LiDAR sectors in the observation (720 UST-10 beams: 10 per sector, 3.75 deg)
SECTORS = 72
#: ranges beyond this count as free (m)
RANGE_CAP_M = 5.0
#: goal distances beyond this read as 1 (m)
GOAL_CAP_M = 10.0
#: the observation's size
OBS_DIM = 4 + SECTORS
#: the policy stops within this of the goal estimate (m), as the classical navigators do
GOAL_STOP_M = 0.5
#: the half-width of the corridor to the goal that must be clear for the goal to count as in sight (m): the
#: Jackal's half width
SIGHT_HALF_WIDTH_M = 0.22
#: the meta ``observation`` of a BARN policy
OBSERVATION = "barn_goal_lidar"


def barn_features(
    scan: LaserScan, pose: Pose2D, velocity: Twist, goal: tuple[float, float], limits: tuple[float, float, float]
) -> np.ndarray:
    """The policy's observation (float32 (:data:`OBS_DIM`,), see the module docstring) from ``scan`` (robot frame),
    the pose estimate ``pose`` and ``goal`` (odom frame, m), the measured ``velocity`` and the robot's ``limits``
    (min v, max v m/s, max w rad/s)."""
    dx, dy = goal[0] - pose.x, goal[1] - pose.y
    bearing = math.atan2(dy, dx) - pose.theta
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    dist = math.hypot(dx, dy)
    _, vmax, wmax = limits
    r = np.asarray(scan.ranges, dtype=np.float64)
    r = np.where(np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max), r, RANGE_CAP_M)
    r = np.minimum(r, RANGE_CAP_M) / RANGE_CAP_M
    k = len(r) // SECTORS
    if k < 1:
        raise ConfigError(f"a BARN policy needs a scan of at least {SECTORS} beams, got {len(r)}")
    sectors = r[: k * SECTORS].reshape(SECTORS, k).min(axis=1)
    head = [bearing / math.pi, min(dist, GOAL_CAP_M) / GOAL_CAP_M, velocity.v / vmax, velocity.w / wmax]
    out = np.concatenate([np.clip(head, -1.0, 1.0), sectors]).astype(np.float32)
    return out


def goal_in_sight(scan: LaserScan, pose: Pose2D, goal: tuple[float, float],
                  half_width_m: float = SIGHT_HALF_WIDTH_M) -> bool:  # fmt: skip
    """Whether the LiDAR sees the way to ``goal`` (odom frame, m) from ``pose``: the goal within the scan's angles
    and range, and every beam within the angle that ``half_width_m`` subtends at each range returning beyond the
    goal's distance (or nothing): a corridor the robot's width clear to the goal."""
    ox = pose.x + math.cos(pose.theta) * scan.origin_x_m - math.sin(pose.theta) * scan.origin_y_m
    oy = pose.y + math.sin(pose.theta) * scan.origin_x_m + math.cos(pose.theta) * scan.origin_y_m
    dx, dy = goal[0] - ox, goal[1] - oy
    dist = math.hypot(dx, dy)
    if dist >= scan.range_max:
        return False
    bearing = math.atan2(dy, dx) - pose.theta
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    a = np.asarray(scan.angles, dtype=np.float64)
    if not a.min() <= bearing <= a.max():
        return False
    r = np.asarray(scan.ranges, dtype=np.float64)
    ret = np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max)
    off = np.abs(np.arctan2(np.sin(a - bearing), np.cos(a - bearing)))
    # a return at range q lies within the corridor when its lateral offset q sin(off) < half width, q cos(off) ahead
    lateral = r * np.sin(off)
    ahead = r * np.cos(off)
    blocking = ret & (off < math.pi / 2) & (lateral < half_width_m) & (ahead < dist)
    return not bool(blocking.any())


def policy_twist(policy: NumpyPolicy, features: np.ndarray, limits: tuple[float, float, float]) -> Twist:
    """The policy's command for ``features``: its action scaled by max v and max w, clamped to ``limits``."""
    a = policy.act(features)
    _, vmax, wmax = limits
    return Twist(float(a[0]) * vmax, float(a[1]) * wmax).clamped(*limits)


def expert_label(cmd: Twist, limits: tuple[float, float, float]) -> np.ndarray:
    """The action (v / max v, w / max w, clipped to [-1, 1]) the policy learns for the expert's ``cmd``."""
    _, vmax, wmax = limits
    return np.clip(np.array([cmd.v / vmax, cmd.w / wmax], dtype=np.float32), -1.0, 1.0)


def check_policy(policy: NumpyPolicy, where: str) -> None:
    """A policy that is not a BARN policy (its observation) is a :class:`~hybridnav.policy.PolicyError`."""
    from hybridnav.policy import PolicyError

    if policy.obs_dim != OBS_DIM or policy.meta.get("observation") != OBSERVATION:
        raise PolicyError(
            f"{where}: not a BARN policy (it reads {policy.obs_dim} entries, observation "
            f"{policy.meta.get('observation')!r}; a BARN policy reads {OBS_DIM}, {OBSERVATION!r}); train one with "
            "`hybridnav barn train` or leave --policy out for the shipped one"
        )


class PolicyDriver:
    """The learned policy alone (a :class:`~hybridnav.navigation.base.Navigator`): its pose from ``pose_source``
    (the wheel odometry), its command from the goal and the scan; it stops within :data:`GOAL_STOP_M` of the goal."""

    def __init__(self, policy: NumpyPolicy, robot: RobotConfig, pose_source: OdometryPose, world: WorldMap) -> None:
        """``world``: the (blank) map of the area, for the run's bookkeeping; the policy does not read it."""
        check_policy(policy, "--policy")
        self.policy, self.robot, self.pose_source, self.world = policy, robot, pose_source, world
        self.limits = robot.body.limits
        self.dt = robot.dt_s
        self.goal = (0.0, 0.0)
        self.mode = "idle"
        self.modes: dict[str, int] = {}
        self._rng = np.random.default_rng(0)
        self._started = False

    def reset(self, goal: tuple[float, float], world: WorldMap | None = None, rng: np.random.Generator | None = None,
              start: Pose2D | None = None) -> None:  # fmt: skip
        self.goal = (float(goal[0]), float(goal[1]))
        self._rng = rng or np.random.default_rng(0)
        self._started = start is not None
        if start is not None:
            self.pose_source.reset(start, self._rng)
        self.mode = "policy"
        self.modes = {}

    def act(self, obs: NavObservation) -> Twist:
        if not self._started:
            self.pose_source.reset(obs.pose, self._rng)
            self._started = True
        pose = self.pose_source.estimate(obs.pose, obs.velocity, self.dt, obs.scan)
        if math.hypot(self.goal[0] - pose.x, self.goal[1] - pose.y) < GOAL_STOP_M:
            self.mode = "goal_reached"
            return Twist(0.0, 0.0)
        self.mode = "policy"
        self.modes["policy"] = self.modes.get("policy", 0) + 1
        return policy_twist(self.policy, barn_features(obs.scan, pose, obs.velocity, self.goal, self.limits),
                            self.limits)  # fmt: skip


class BarnHybrid:
    """The hybrid switch on BARN (a :class:`~hybridnav.navigation.base.Navigator`): the classical navigator runs
    every step (its costmap and pose estimate stay current); its command drives unless the goal is in the LiDAR's
    line of sight (:func:`goal_in_sight`), when the policy's does. A safety shield, as the paper hybrid's: a policy
    command whose arc, held for ``shield_horizon_s``, would bring the body's outline onto a lethal cell of the
    classical navigator's costmap is replaced by the classical command (None: no shield). A policy that stalls (the
    goal less than ``stall_progress_m`` nearer after ``stall_s`` of driving) hands over to the classical navigator
    for ``hold_s``. ``modes`` counts the steps of each (policy, classical, shield)."""

    def __init__(self, classical: ClassicalNavigator, policy: NumpyPolicy, stall_s: float = 3.0,
                 stall_progress_m: float = 0.3, hold_s: float = 3.0,
                 shield_horizon_s: float | None = 1.0) -> None:  # fmt: skip
        check_policy(policy, "--policy")
        self.classical, self.policy = classical, policy
        self.stall_s, self.stall_progress_m, self.hold_s = stall_s, stall_progress_m, hold_s
        self.shield_horizon_s = shield_horizon_s
        self.limits = classical.limits
        self.mode = "idle"
        self.modes: dict[str, int] = {}
        self._policy_since: tuple[float, float] | None = None  # (time, goal distance) when the policy took over
        self._hold_until = -math.inf

    @property
    def world(self) -> WorldMap:
        return self.classical.world

    def reset(self, goal: tuple[float, float], world: WorldMap | None = None, rng: np.random.Generator | None = None,
              start: Pose2D | None = None) -> None:  # fmt: skip
        self.classical.reset(goal, world, rng, start=start)
        self.mode = "navigate"
        self.modes = {}
        self._policy_since = None
        self._hold_until = -math.inf

    def act(self, obs: NavObservation) -> Twist:
        cmd = self.classical.act(obs)
        pose = self.classical.pose_estimate
        goal = self.classical.goal
        use = (
            self.classical.mode != "goal_reached" and pose is not None and obs.time_s >= self._hold_until
            and goal_in_sight(obs.scan, pose, goal)
        )  # fmt: skip
        if use and pose is not None:
            dist = math.hypot(goal[0] - pose.x, goal[1] - pose.y)
            if self._policy_since is None:
                self._policy_since = (obs.time_s, dist)
            t0, d0 = self._policy_since
            if obs.time_s - t0 >= self.stall_s:
                if d0 - dist < self.stall_progress_m:  # stalled: the classical navigator drives for a while
                    self._hold_until, use = obs.time_s + self.hold_s, False
                self._policy_since = (obs.time_s, dist)
        if use and pose is not None:
            mine = policy_twist(self.policy, barn_features(obs.scan, pose, obs.velocity, goal, self.limits),
                                self.limits)  # fmt: skip
            if self.safe(mine, pose):
                self.mode, cmd = "policy", mine
            else:
                self.mode = "shield"
        else:
            self.mode = "classical"
            self._policy_since = None
        self.modes[self.mode] = self.modes.get(self.mode, 0) + 1
        return cmd

    def safe(self, cmd: Twist, pose: Pose2D) -> bool:
        """Whether ``cmd`` held for the shield's horizon from ``pose`` (odom frame) keeps the body's padded outline
        off the lethal cells of the classical navigator's costmap (checked every 0.05 s of the arc)."""
        from hybridnav.planning.outline import outline_free

        if self.shield_horizon_s is None:
            return True
        outline = self.classical.outline
        cm = self.classical.costmap
        x, y, th = pose.x, pose.y, pose.theta
        dt = 0.05
        for _ in range(max(1, int(round(self.shield_horizon_s / dt)))):
            th_mid = th + 0.5 * cmd.w * dt
            x, y, th = x + cmd.v * dt * math.cos(th_mid), y + cmd.v * dt * math.sin(th_mid), th + cmd.w * dt
            if not outline_free(cm, outline, x, y, th):
                return False
        return True


# ---------------------------------------------------------------------------------------------- training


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
            a = np.clip(label + noise.normal(0.0, spec.noise, 2), -1.0, 1.0)
            drive = Twist(float(a[0]) * limits[1], float(a[1]) * limits[2]).clamped(*limits)
        else:
            assert policy is not None
            drive = policy_twist(policy, feats, limits)
        _, _, term, trunc, info = env.step(command_action(env, cfg.robot.clamp(drive)))
        xy = info["pose"][:2]
        outcome = clock.step((float(xy[0]), float(xy[1])), bool(info["collision"]))
        if outcome is None and (term or trunc):
            outcome = "success" if info["success"] else "collision" if info["collision"] else "timeout"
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
    workers = spec.workers or min(mp.cpu_count(), 8)
    if workers <= 1:
        _worker_init(source, indices, spec, policy)
        out = []
        for t in tasks:
            out.append(_worker_job(t))
            on_done(len(out))
        return out
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(source, indices, spec, policy)) as pool:  # fmt: skip
        out = []
        for r in pool.map(_worker_job, tasks):
            out.append(r)
            on_done(len(out))
        return out


CHECKPOINT = "barn_dagger.npz"
POLICY_FILE = "barn_policy.npz"


def barn_dagger(source: str, train_worlds: Sequence[int], spec: BarnTrainSpec, out: pathlib.Path,
                resume: bool = False, say: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Train a BARN policy by DAgger (module docstring) on the worlds ``train_worlds`` of ``source`` (the BARN
    ``.tar.xz`` or folder); write ``out/barn_policy.npz`` (the best iteration's), ``out/barn_dagger.npz`` (the
    checkpoint, each iteration), ``out/training.json`` / ``.md`` / ``.png``. With ``resume``, continue from the
    checkpoint. Returns the training record."""
    from hybridnav.io import atomic_savez, atomic_write_text, read_npz
    from hybridnav.learning.checkpoint import CheckpointError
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
    best: tuple[float, float, int] | None = None
    ck = out / CHECKPOINT
    if resume and ck.exists():
        z = read_npz(ck, "BARN training checkpoint", CheckpointError)
        try:
            data_o, data_a = np.asarray(z["obs"], np.float32), np.asarray(z["act"], np.float32)
            import jax.numpy as jnp

            params = [(jnp.asarray(z[f"W{i}"]), jnp.asarray(z[f"b{i}"])) for i in range(len(sizes) - 1)]
            record = json.loads(bytes(z["record"]).decode())
            if data_o.shape[1:] != (OBS_DIM,) or any(
                w.shape != (a, b) for (w, _), a, b in zip(params, sizes[:-1], sizes[1:], strict=True)
            ):
                raise ValueError(f"observations {data_o.shape[1:]}, weights {[w.shape for w, _ in params]}")
        except (KeyError, ValueError, TypeError) as e:
            raise CheckpointError(
                f"{ck}: does not fit this run ({e}); resume with the settings it was started with, or start again "
                "in another folder"
            ) from e
        actor.set_params(params)
        history = list(record["history"])
        start_it = len(history)
        for h in history:
            if h["policy_runs"]:
                key = (h["policy_success"], h["policy_score"], h["iteration"])
                best = key if best is None or key > best else best
        say(f"barn train: resumed at iteration {start_it} ({len(data_o)} labelled steps)")
    rng = np.random.default_rng([spec.seed, 31])
    for _ in range(start_it):  # the draws of the iterations done, so a resumed run goes on as an unbroken one
        rng.choice(len(indices), size=min(spec.runs_per_iteration, len(indices)), replace=False)
        rng.random(min(spec.runs_per_iteration, len(indices)))
    t_start = time.perf_counter()
    for it in range(start_it, spec.iterations):
        t0 = time.perf_counter()
        picks = rng.choice(len(indices), size=min(spec.runs_per_iteration, len(indices)), replace=False)
        beta = 1.0 if it == 0 else spec.beta**it
        by_expert = rng.random(len(picks)) < beta
        policy = None if it == 0 else actor.policy({})
        tasks = [(indices[int(p)], it, bool(e)) for p, e in zip(picks, by_expert, strict=True)]
        tasks.sort(key=lambda t: t[0])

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
        entry = {
            "iteration": it, "beta": beta, "runs": len(runs), "policy_runs": len(own),
            # the figures of the runs the policy of the previous iteration drove (iteration 0: the expert's)
            "policy_success": float(np.mean([r.success for r in own])) if own else None,
            "policy_collision": float(np.mean([r.collided for r in own])) if own else None,
            "policy_score": float(np.mean([r.score for r in own])) if own else None,
            "expert_success": float(np.mean([r.success for r in runs if r.expert_drove]))
            if any(r.expert_drove for r in runs) else None,
            "labelled_steps": int(len(data_o)), "loss": loss, "rollout_s": round(t_roll, 1),
            "wall_s": round(time.perf_counter() - t0, 1),
        }  # fmt: skip
        history.append(entry)
        own_success = f"{entry['policy_success']:.3f}" if own else "-"
        eta = (time.perf_counter() - t_start) / (it + 1 - start_it) * (spec.iterations - it - 1)
        say(
            f"barn train: iteration {it} done: {len(data_o)} labels, loss {loss:.4f}, policy success {own_success}, "
            f"{entry['wall_s']} s; ETA {eta:.0f} s"
        )
        # the policy that drove this iteration's runs is the previous fit's: keep it if it is the best so far
        if own:
            key = (float(entry["policy_success"] or 0.0), float(entry["policy_score"] or 0.0), it)
            if best is None or key > best:
                best = key
                assert policy is not None
                _save_policy(policy, out / POLICY_FILE, spec, indices, it - 1, entry)
        record = {"spec": asdict(spec), "train_worlds": list(indices), "history": history}
        arrays: dict[str, Any] = {"obs": data_o, "act": data_a}
        arrays |= actor.arrays()
        arrays["record"] = np.frombuffer(json.dumps(record).encode(), dtype=np.uint8)
        atomic_savez(ck, **arrays)
    if best is None:  # no policy runs yet (one iteration): the last fit
        _save_policy(actor.policy({}), out / POLICY_FILE, spec, indices, spec.iterations - 1, history[-1])
    record = {"spec": asdict(spec), "train_worlds": list(indices), "history": history,
              "kept_iteration": best[2] - 1 if best else spec.iterations - 1}  # fmt: skip
    atomic_write_text(out / "training.json", json.dumps(record, indent=1) + "\n")
    atomic_write_text(out / "training.md", _training_md(record))
    _training_png(record, out / "training.png")
    return record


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
