"""The closed loop between a simulator env and a navigator, in one place: observation -> navigator -> clamp ->
env action. ``hybridnav evaluate``, the demo and the demonstration recorder all step through here.

A navigator sees a :class:`~hybridnav.types.NavObservation` (scan, measured pose, velocity, target column, camera
frame), exactly what the ROS node gives it on a robot; its :class:`~hybridnav.types.Twist` is clamped to the robot's
limits and turned into the env's normalized action (the inverse of the paper's Eq. 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.conditions import Latency, TargetError
from hybridnav.envs.nav import NavEnv
from hybridnav.latency import LagLines
from hybridnav.navigation.base import Navigator
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist


def observation(env: NavEnv, info: dict[str, Any]) -> NavObservation:
    """The navigator's view of ``env`` now: scan, measured (true) pose, velocity, target column, camera frame."""
    sim = env.sim
    lc = env.config.lidar
    scan = LaserScan(sim.scans[0].copy(), sim.angles, lc.min_range_m, lc.max_range_m, lc.mount_x_m, lc.mount_y_m)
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


def marked_target(
    env: NavEnv, target: np.ndarray, error: TargetError | None, rng: np.random.Generator | None
) -> np.ndarray:
    """The target position (x, y, map frame, m) as the map-based navigators are told it: ``target`` itself, or with
    ``error`` drawn from ``rng`` until the marked point is on the map and off its static obstacles."""
    target = np.asarray(target[:2], dtype=np.float64)
    if error is None or not error.active:
        return target.copy()
    if rng is None:
        raise ValueError("a target error needs a random generator")
    sim = env.sim
    x0, y0, x1, y1 = sim.world.bounds
    for _ in range(error.max_draws):
        p: np.ndarray = target + error.offset(rng)
        inside = x0 <= p[0] <= x1 and y0 <= p[1] <= y1
        if inside and sim.static_clearance(p[0], p[1], error.clearance_m) >= error.clearance_m:
            return p
    return target.copy()


def start_episode(
    env: NavEnv,
    nav: Navigator,
    seed: int | None,
    rng: np.random.Generator,
    target_error: TargetError | None = None,
    error_rng: np.random.Generator | None = None,
) -> dict[str, Any]:
    """Reset ``env`` with ``seed`` and aim ``nav`` at the episode's target as marked on the map (its true position,
    or with ``target_error`` drawn from ``error_rng``); returns the info, with that position as
    ``info["marked_goal"]``."""
    _, info = env.reset(seed=seed)
    marked = marked_target(env, info["goal"], target_error, error_rng)
    info["marked_goal"] = marked
    nav.reset((float(marked[0]), float(marked[1])), env.sim.world, rng)
    return info


class DelayLine:
    """The latency between the world and a navigator (:class:`~hybridnav.conditions.Latency`): observations go in
    as they are taken and come out ``sense_steps`` (+1 with ``jitter_prob``) periods later; commands go in as the
    navigator makes them and reach the wheels ``act_steps`` periods later (zero before the first one arrives). One
    stream of :class:`hybridnav.latency.LagLines` with the latency's fixed lags; ``rng`` draws the late periods."""

    def __init__(self, latency: Latency, rng: np.random.Generator) -> None:
        self.latency = latency
        self._rng = rng
        self._lines = LagLines(1, latency.sense_steps, latency.act_steps)
        self._lines.sense[0] = latency.sense_steps
        self._lines.act[0] = latency.act_steps

    def sensed(self, obs: NavObservation) -> NavObservation:
        """The observation the navigator gets now, given the one just taken."""
        late = self.latency.jitter_prob > 0 and self._rng.random() < self.latency.jitter_prob
        seen: NavObservation = self._lines.sensed([obs], np.array([late]))[0]
        return seen

    def actuated(self, cmd: Twist) -> Twist:
        """The command that reaches the wheels now, given the one just made."""
        v, w = self._lines.actuated(np.array([[cmd.v, cmd.w]]))[0]
        return Twist(float(v), float(w))


def sensed_observation(env: NavEnv, info: dict[str, Any], delay: DelayLine | None = None) -> NavObservation:
    """What the navigator sees this step: the observation behind ``info``, or through ``delay`` a late one."""
    obs = observation(env, info)
    return delay.sensed(obs) if delay is not None else obs


def command_action(env: NavEnv, cmd: Twist, delay: DelayLine | None = None) -> np.ndarray:
    """The env action (float32 (2,), normalized) for the clamped command ``cmd`` made now (through ``delay``, the
    one that reaches the wheels now)."""
    applied = delay.actuated(cmd) if delay is not None else cmd
    return env.config.robot.to_action(applied)


def navigator_action(
    env: NavEnv, nav: Navigator, info: dict[str, Any], delay: DelayLine | None = None
) -> tuple[np.ndarray, Twist]:
    """The env action (float32 (2,), normalized) for ``nav``'s command this step, and the clamped command the
    navigator made; with ``delay``, the navigator sees a late observation and its command arrives late."""
    cmd = env.config.robot.clamp(nav.act(sensed_observation(env, info, delay)))
    return command_action(env, cmd, delay), cmd


@dataclass(frozen=True)
class LoopStep:
    """One closed-loop step: the command sent, the navigator's mode when it chose it, and the env's answer."""

    command: Twist
    mode: str
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


def closed_loop_step(env: NavEnv, nav: Navigator, info: dict[str, Any], delay: DelayLine | None = None) -> LoopStep:
    """Ask ``nav`` for a command on the observation behind ``info`` (through ``delay``, if any), step ``env``."""
    return step_on(env, nav, sensed_observation(env, info, delay), delay)


def step_on(env: NavEnv, nav: Navigator, sensed: NavObservation, delay: DelayLine | None = None) -> LoopStep:
    """Ask ``nav`` for a command on ``sensed`` (from :func:`sensed_observation`), step ``env`` with it."""
    cmd = env.config.robot.clamp(nav.act(sensed))
    mode = nav.mode
    _, reward, terminated, truncated, new_info = env.step(command_action(env, cmd, delay))
    return LoopStep(cmd, mode, float(reward), bool(terminated), bool(truncated), new_info)
