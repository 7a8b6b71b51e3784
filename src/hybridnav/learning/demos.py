"""Demonstrations: (observation, action) pairs from a scripted expert, saved as ``.npz`` with metadata.

The expert is the classical navigator (A* + DWA) with the ground-truth pose, driving the same env the policy will
see; each step records the env's observation (Eq. 3 layout) and the expert's command as the normalized action of
Eq. 1. Format: ``obs`` (N, obs_dim) float32, ``act`` (N, 2) float32, ``episode`` (N,) int, and ``meta`` (JSON:
map, beams, seeds, source, episodes, success).
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.envs.nav import NavEnv


@dataclass
class Demonstrations:
    obs: np.ndarray
    act: np.ndarray
    episode: np.ndarray
    meta: dict[str, Any]

    def save(self, path: str | pathlib.Path) -> None:
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            obs=self.obs,
            act=self.act,
            episode=self.episode,
            meta=np.frombuffer(json.dumps(self.meta).encode(), dtype=np.uint8),
        )

    @staticmethod
    def load(path: str | pathlib.Path) -> Demonstrations:
        with np.load(path, allow_pickle=False) as z:
            return Demonstrations(z["obs"], z["act"], z["episode"], json.loads(bytes(z["meta"]).decode()))


class TargetSeeker:
    """An expert that acts on what the policy sees: with the target in view, steer to centre its column and
    drive, slowing and turning away for close LiDAR returns; without it, turn in place (left) to search. Its
    actions are a function of the observation, so a policy can imitate them."""

    def __init__(self, env: NavEnv) -> None:
        self.env = env
        self.half_fov = np.radians(env.config.camera.hfov_deg) / 2
        self.angles = env.sim.angles
        self.max_r = env.config.lidar.max_range_m

    def act(self, obs: np.ndarray) -> np.ndarray:
        k = len(self.angles)
        target = float(obs[0])
        ranges = np.asarray(obs[1 : 1 + k], dtype=np.float64) * self.max_r
        if target > 1.0:  # not visible
            return np.array([-1.0 + 2.0 * 0.5, 0.8], dtype=np.float32)  # v = 0, turn left
        bearing = -target * self.half_fov  # image right = robot's right = negative bearing
        fx, fy = np.cos(bearing), np.sin(bearing)
        a = np.arctan2(np.sin(self.angles), np.cos(self.angles))
        # returns near the target's bearing at about the target's distance are the target: no repulsion
        near_target = np.abs(np.arctan2(np.sin(a - bearing), np.cos(a - bearing))) < np.radians(35)
        close = (ranges < 0.6) & ~near_target
        if close.any():
            push = 0.25 * (1.0 / np.maximum(ranges[close], 0.05) - 1.0 / 0.6)
            fx -= float(np.sum(push * np.cos(a[close])))
            fy -= float(np.sum(push * np.sin(a[close])))
        heading = float(np.arctan2(fy, fx))
        w = float(np.clip(2.0 * heading / np.pi * 1.6, -1.0, 1.0))
        front = (np.abs(a) < np.radians(30)) & ~near_target
        front_min = float(ranges[front].min()) if front.any() else self.max_r
        speed = max(0.0, np.cos(heading)) * min(1.0, front_min / 0.4)
        if abs(heading) > np.radians(60):
            speed = 0.0
        vmin, vmax = self.env.config.robot.min_v_mps, self.env.config.robot.max_v_mps
        v = speed * vmax
        return np.array([2.0 * (v - vmin) / (vmax - vmin) - 1.0, w], dtype=np.float32)


#: an expert: (episode index, observation, info) -> normalized action (Eq. 1), called every step
Expert = Callable[[int, np.ndarray, dict[str, Any]], np.ndarray]


def record(
    env: NavEnv, expert: Expert, episodes: int, seed: int, source: str, only_success: bool = True
) -> Demonstrations:
    """Drive ``episodes`` episodes (env seeds seed, seed+1, ...) with ``expert`` and keep the (obs, action) pairs
    of the successful ones (all, with ``only_success=False``)."""
    obs_l, act_l, ep_l = [], [], []
    n_ok = 0
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        eo, ea = [], []
        done = False
        while not done:
            a = expert(i, obs, info)
            eo.append(obs)
            ea.append(a)
            obs, _, te, tr, info = env.step(a)
            done = te or tr
        if info["success"] or not only_success:
            n_ok += int(info["success"])
            obs_l.extend(eo)
            act_l.extend(ea)
            ep_l.extend([i] * len(eo))
    meta = {
        "map": env.config.map,
        "beams": env.config.lidar.beams,
        "seeds": [seed, seed + episodes - 1],
        "source": source,
        "episodes": episodes,
        "successful": n_ok,
    }
    return Demonstrations(
        np.array(obs_l, dtype=np.float32).reshape(-1, env.sim.obs_dim),
        np.array(act_l, dtype=np.float32).reshape(-1, 2),
        np.array(ep_l, dtype=np.int64),
        meta,
    )


def record_seeker(env: NavEnv, episodes: int, seed: int, only_success: bool = True) -> Demonstrations:
    """Demonstrations of :class:`TargetSeeker` (acts on the observation alone)."""
    seeker = TargetSeeker(env)
    return record(
        env,
        lambda _i, obs, _info: seeker.act(obs),
        episodes,
        seed,
        "target seeker (observation-only expert)",
        only_success,
    )


def record_expert(env: NavEnv, episodes: int, seed: int, only_success: bool = True) -> Demonstrations:
    """Drive ``episodes`` episodes (seeds seed, seed+1, ...) with the classical navigator on ground truth."""
    from hybridnav.eval.evaluate import _normalize, make_navigator, observation

    nav = make_navigator("navigation", env, "ground_truth")
    rc = env.config.robot
    current = [-1]

    def act(i: int, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if current[0] != i:  # a new episode: aim the navigator at its target
            current[0] = i
            nav.reset((float(info["goal"][0]), float(info["goal"][1])), env.sim.world, np.random.default_rng(seed + i))
        cmd = nav.act(observation(env, info)).clamped(rc.min_v_mps, rc.max_v_mps, rc.max_w_radps)
        return np.array([_normalize(cmd.v, rc.min_v_mps, rc.max_v_mps), cmd.w / rc.max_w_radps], dtype=np.float32)

    return record(env, act, episodes, seed, "classical navigator, ground-truth pose", only_success)
