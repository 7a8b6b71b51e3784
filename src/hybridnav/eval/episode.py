"""One closed-loop episode: its record, and its run step by step (:class:`EpisodeRun`), which the one-at-a-time
runner (:func:`run_episode`) and the lockstep runner (:mod:`hybridnav.eval.lockstep`) share."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hybridnav.closed_loop import DelayLine, LoopStep, sensed_observation, start_episode, step_on
from hybridnav.conditions import IDEAL, Conditions
from hybridnav.envs.nav import NavEnv
from hybridnav.navigation.base import Navigator
from hybridnav.types import NavObservation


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


class EpisodeRun:
    """One closed-loop episode in progress: :func:`run_episode` steps one, the lockstep runner
    (:mod:`hybridnav.eval.lockstep`) many side by side, through the same two calls per control step:
    :meth:`sense` (the observation the navigator gets) and :meth:`advance` (its command on that observation, the
    env's step). The episode's streams are its own (see :func:`run_episode`), so its record does not depend on
    what runs beside it."""

    def __init__(
        self,
        env: NavEnv,
        nav: Navigator,
        index: int,
        seed: int,
        keep_trajectory: bool = False,
        conditions: Conditions = IDEAL,
    ) -> None:
        self.env, self.nav, self.index, self.seed, self.keep = env, nav, index, seed, keep_trajectory
        self.info = start_episode(
            env,
            nav,
            seed + index,
            np.random.default_rng([seed, index]),
            conditions.target_error,
            np.random.default_rng([seed, index, 1]),
        )
        self.start = self.info["pose"].copy()
        self.goal = self.info["goal"].copy()
        self.marked = self.info["marked_goal"]
        self.first_path_m = float(self.info.get("shortest_path_m", math.nan))
        self.traj = [self.start.tolist()]
        self.total = 0.0
        self.modes: dict[str, int] = {}
        self.terminated = self.truncated = False
        self.steps = 0
        self.length = 0.0
        lat = conditions.latency
        self.delay = DelayLine(lat, np.random.default_rng([seed, index, 2])) if lat.active else None
        self.ws: list[float] = []

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    def sense(self) -> NavObservation:
        """The observation the navigator gets this step (late, under the conditions' latency)."""
        return sensed_observation(self.env, self.info, self.delay)

    def advance(self, sensed: NavObservation) -> LoopStep:
        """The navigator's command on ``sensed`` (this step's :meth:`sense`), the env stepped with it."""
        prev = self.info["pose"]
        st = step_on(self.env, self.nav, sensed, self.delay)
        self.ws.append(st.command.w)
        self.info, self.terminated, self.truncated = st.info, st.terminated, st.truncated
        self.modes[st.mode] = self.modes.get(st.mode, 0) + 1
        self.total += st.reward
        self.steps += 1
        pose = self.info["pose"]
        self.length += float(math.hypot(pose[0] - prev[0], pose[1] - prev[1]))
        if self.keep:
            self.traj.append(pose.tolist())
        return st

    def record(self) -> EpisodeRecord:
        """The finished episode's record."""
        info, length, steps = self.info, self.length, self.steps
        # the env has it already when the episode's step limit came from it
        fp = self.first_path_m
        shortest = fp if np.isfinite(fp) else shortest_length(self.env, self.start, self.goal)
        success = bool(info["success"])
        spl = (shortest / max(length, shortest)) if success and shortest > 0 else (1.0 if success else 0.0)
        return EpisodeRecord(
            index=self.index,
            seed=self.seed + self.index,
            success=success,
            collision=bool(info["collision"]),
            timeout=bool(self.truncated and not self.terminated),
            reward=float(self.total),
            steps=steps,
            time_s=float(info["time_s"]),
            path_length_m=length,
            shortest_m=shortest,
            spl=float(spl),
            start=self.start.tolist(),
            goal=self.goal.tolist(),
            modes={k: v / steps for k, v in self.modes.items()},
            trajectory=self.traj if self.keep else [],
            marked_goal=[float(v) for v in self.marked],
            **oscillation(np.asarray(self.ws), length),
        )


def run_episode(
    env: NavEnv,
    nav: Navigator,
    index: int,
    seed: int,
    keep_trajectory: bool = False,
    conditions: Conditions = IDEAL,
    on_step: Callable[[NavEnv, Navigator, dict[str, Any], Any], None] | None = None,
) -> EpisodeRecord:
    """One closed-loop episode of ``nav`` in ``env`` (reset with ``seed + index``) under ``conditions``; the pose
    noise comes from ``default_rng([seed, index])``, the target error from its own stream
    ``default_rng([seed, index, 1])`` and the latency jitter from ``default_rng([seed, index, 2])``, so each leaves
    the others unchanged."""
    run = EpisodeRun(env, nav, index, seed, keep_trajectory, conditions)
    while not run.done:
        st = run.advance(run.sense())
        if on_step is not None:
            on_step(env, nav, run.info, st)
    return run.record()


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
