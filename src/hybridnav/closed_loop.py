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

from hybridnav.conditions import TargetError
from hybridnav.envs.nav import NavEnv
from hybridnav.navigation.base import Navigator
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist


def observation(env: NavEnv, info: dict[str, Any]) -> NavObservation:
    """The navigator's view of ``env`` now: scan, measured (true) pose, velocity, target column, camera frame."""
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
    from hybridnav.sim import core as C

    sim = env.sim
    x0, y0, x1, y1 = sim.world.bounds
    no_boxes, no_circles = np.zeros((0, 7)), np.zeros((0, 4))
    for _ in range(error.max_draws):
        p: np.ndarray = target + error.offset(rng)
        inside = x0 <= p[0] <= x1 and y0 <= p[1] <= y1
        if inside and C.clearance(p[0], p[1], error.clearance_m, sim.S, no_boxes, no_circles) >= error.clearance_m:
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


def navigator_action(env: NavEnv, nav: Navigator, info: dict[str, Any]) -> tuple[np.ndarray, Twist]:
    """The env action (float32 (2,), normalized) for ``nav``'s command this step, and the clamped command."""
    body = env.config.robot
    cmd = body.clamp(nav.act(observation(env, info)))
    return body.to_action(cmd), cmd


@dataclass(frozen=True)
class LoopStep:
    """One closed-loop step: the command sent, the navigator's mode when it chose it, and the env's answer."""

    command: Twist
    mode: str
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


def closed_loop_step(env: NavEnv, nav: Navigator, info: dict[str, Any]) -> LoopStep:
    """Ask ``nav`` for a command on the observation behind ``info``, step ``env`` with it."""
    action, cmd = navigator_action(env, nav, info)
    mode = nav.mode
    _, reward, terminated, truncated, new_info = env.step(action)
    return LoopStep(cmd, mode, float(reward), bool(terminated), bool(truncated), new_info)
