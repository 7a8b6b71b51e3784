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


def start_episode(env: NavEnv, nav: Navigator, seed: int | None, rng: np.random.Generator) -> dict[str, Any]:
    """Reset ``env`` with ``seed`` and aim ``nav`` at the episode's target (its map position); returns the info."""
    _, info = env.reset(seed=seed)
    nav.reset((float(info["goal"][0]), float(info["goal"][1])), env.sim.world, rng)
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
