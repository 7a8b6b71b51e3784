"""Demonstrations: (observation, action) pairs from a scripted expert, saved as ``.npz`` with metadata.

Experts: :class:`TargetSeeker` (acts on the observation alone, so a policy can imitate it), the classical
navigator (A* + DWA) on the ground-truth pose, and a human at the keyboard (``hybridnav teleop``). Each step
records the env's observation (Eq. 3 layout) and the command as the normalized action of Eq. 1.

Format (``.npz``): ``obs`` (N, obs_dim) float32, ``act`` (N, 2) float32, ``episode`` (N,) int64; for seeding a
replay buffer also ``reward`` (N,) float32, ``next_obs`` (N, obs_dim) float32 and ``terminated`` (N,) bool;
``meta`` is JSON (map, beams, seeds, source, episodes, successful).
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.envs.nav import NavEnv
from hybridnav.geometry import wrap_angles
from hybridnav.io import atomic_path


@dataclass
class Demonstrations:
    obs: np.ndarray
    act: np.ndarray
    episode: np.ndarray
    meta: dict[str, Any]
    reward: np.ndarray | None = None
    next_obs: np.ndarray | None = None
    terminated: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def has_transitions(self) -> bool:
        """Whether rewards and next observations were recorded (needed to seed a replay buffer)."""
        return self.reward is not None and self.next_obs is not None and self.terminated is not None

    def save(self, path: str | pathlib.Path) -> None:
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        extra: dict[str, np.ndarray] = {}
        if self.reward is not None and self.next_obs is not None and self.terminated is not None:
            extra = {"reward": self.reward, "next_obs": self.next_obs, "terminated": self.terminated}
        with atomic_path(path) as tmp:
            np.savez_compressed(
                tmp,
                obs=self.obs,
                act=self.act,
                episode=self.episode,
                meta=np.frombuffer(json.dumps(self.meta).encode(), dtype=np.uint8),
                **extra,  # type: ignore[arg-type]
            )

    @staticmethod
    def load(path: str | pathlib.Path) -> Demonstrations:
        """Read a ``.npz`` written by :meth:`save` (or by hand in the same format); :class:`ConfigError` saying
        what is wrong with a file that is not one."""
        from hybridnav.config import ConfigError
        from hybridnav.io import read_npz

        z = read_npz(path, "demonstrations .npz", ConfigError)
        missing = [k for k in ("obs", "act", "episode", "meta") if k not in z]
        if missing:
            raise ConfigError(f"{path}: demonstrations need arrays obs, act, episode, meta; missing {missing}")
        try:
            meta = json.loads(bytes(z["meta"]).decode())
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{path}: the demonstrations' meta is not JSON ({e})") from e
        d = Demonstrations(z["obs"], z["act"], z["episode"], meta if isinstance(meta, dict) else {})
        if all(k in z for k in ("reward", "next_obs", "terminated")):
            d.reward, d.next_obs, d.terminated = z["reward"], z["next_obs"], z["terminated"]
        n = len(d.obs) if d.obs.ndim else -1
        if d.obs.ndim != 2 or d.act.shape != (n, 2) or d.episode.shape != (n,):
            raise ConfigError(
                f"{path}: shapes obs {d.obs.shape}, act {d.act.shape}, episode {d.episode.shape} disagree"
            )
        extra = [a for a in (d.reward, d.next_obs, d.terminated) if a is not None]
        if extra and (len(d.reward) != n or d.next_obs.shape != d.obs.shape or len(d.terminated) != n):  # type: ignore[arg-type, union-attr]
            raise ConfigError(f"{path}: reward / next_obs / terminated do not match obs {d.obs.shape}")
        for name, a in (("obs", d.obs), ("act", d.act), ("reward", d.reward), ("next_obs", d.next_obs)):
            if a is not None and (not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a))):
                raise ConfigError(f"{path}: {name} must be finite numbers; record the demonstrations again")
        return d

    def concat(self, other: Demonstrations) -> Demonstrations:
        """Both sets of pairs in one (episode numbers of ``other`` shifted after this one's)."""
        if self.obs.shape[1] != other.obs.shape[1]:
            raise ValueError(f"observation sizes differ: {self.obs.shape[1]} vs {other.obs.shape[1]}")
        shift = int(self.episode.max()) + 1 if len(self.episode) else 0
        both = self.has_transitions and other.has_transitions
        return Demonstrations(
            np.concatenate([self.obs, other.obs]),
            np.concatenate([self.act, other.act]),
            np.concatenate([self.episode, other.episode + shift]),
            {**self.meta, "sources": [self.meta.get("source"), other.meta.get("source")]},
            np.concatenate([self.reward, other.reward]) if both else None,  # type: ignore[list-item]
            np.concatenate([self.next_obs, other.next_obs]) if both else None,  # type: ignore[list-item]
            np.concatenate([self.terminated, other.terminated]) if both else None,  # type: ignore[list-item]
        )


class TargetSeeker:
    """An expert that acts on what the policy sees: with the target in view, steer to centre its column and
    drive, slowing and turning away from close LiDAR returns (except those around the target's bearing, which
    are the target itself); without it, search by driving a left arc (heading ``search_heading_deg`` to the
    left of straight ahead) with the same obstacle avoidance, which also gets it out from behind an occluding
    obstacle. Its actions are a function of the observation, so a policy can imitate them (docs/learning.md gives
    its success rates).
    """

    def __init__(self, env: NavEnv, search_heading_deg: float = 25.0, target_cone_deg: float = 35.0) -> None:
        self.env = env
        self.half_fov = np.radians(env.config.camera.hfov_deg) / 2
        self.angles = wrap_angles(env.sim.angles)
        self.max_r = env.config.lidar.max_range_m
        self.search = np.radians(search_heading_deg)
        self.cone = np.radians(target_cone_deg)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Normalized action (Eq. 1) for one observation (Eq. 3 layout)."""
        k = len(self.angles)
        target = float(obs[0])
        ranges = np.asarray(obs[1 : 1 + k], dtype=np.float64) * self.max_r
        a = self.angles
        if target > 1.0:  # not visible: search
            bearing = float(self.search)
            near_target = np.zeros(k, dtype=bool)
        else:
            bearing = -target * self.half_fov  # image right = robot's right = negative bearing
            near_target = np.abs(wrap_angles(a - bearing)) < self.cone
        fx, fy = np.cos(bearing), np.sin(bearing)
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
    obs_l: list[np.ndarray] = []
    act_l: list[np.ndarray] = []
    ep_l: list[int] = []
    rew_l: list[float] = []
    nxt_l: list[np.ndarray] = []
    term_l: list[bool] = []
    n_ok = 0
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        eo, ea, er, en, et = [], [], [], [], []
        done = False
        while not done:
            a = np.asarray(expert(i, obs, info), dtype=np.float32)
            eo.append(obs)
            ea.append(a)
            obs, r, te, tr, info = env.step(a)
            er.append(float(r))
            en.append(obs)
            et.append(bool(te))
            done = te or tr
        if info["success"] or not only_success:
            n_ok += int(info["success"])
            obs_l.extend(eo)
            act_l.extend(ea)
            ep_l.extend([i] * len(eo))
            rew_l.extend(er)
            nxt_l.extend(en)
            term_l.extend(et)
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
        np.array(rew_l, dtype=np.float32),
        np.array(nxt_l, dtype=np.float32).reshape(-1, env.sim.obs_dim),
        np.array(term_l, dtype=bool),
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
    from hybridnav.closed_loop import navigator_action
    from hybridnav.navigation.factory import build_navigator

    nav = build_navigator("navigation", env.sim.world, env.config.robot_config(), {"pose": "ground_truth"})
    current = [-1]

    def act(i: int, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if current[0] != i:  # a new episode: aim the navigator at its target
            current[0] = i
            nav.reset((float(info["goal"][0]), float(info["goal"][1])), env.sim.world, np.random.default_rng(seed + i))
        return navigator_action(env, nav, info)[0]

    return record(env, act, episodes, seed, "classical navigator, ground-truth pose", only_success)


class MemorySeeker:
    """An expert for the memory observation (``observation.memory``, :class:`~hybridnav.policy.memory.TargetMemory`):
    it acts on [Target, scan, memory] alone, batched over robots, so a policy with the same input can imitate it.

    - never seen the target: turn on the spot for ``spin_s`` (a full look around), then search with a left arc;
    - seen (now or before): head for where it was last seen, pushed away from close LiDAR returns (but not from
      the target itself: returns near its bearing and at its distance) and steered past an obstacle on the side
      where the target lies, so it goes around a cylinder that hides the target instead of stopping in front of it;
    - slow down with little room ahead; turn on the spot when the way to go is more than 60 degrees off;
    - a return behind the robot, closer than ``threat_m`` and nearer than in the previous scan by more than
      ``threat_mps`` x dt (an obstacle coming at it): flee straight away from it, which overrides the rest.

    docs/learning.md gives its success rates and what the threat rule is for.
    """

    def __init__(
        self,
        config: Any,
        beam_angles: np.ndarray,
        spin_s: float = 3.0,
        search_heading_deg: float = 25.0,
        target_cone_deg: float = 20.0,
        influence_m: float = 0.6,
        threat_m: float = 0.45,
        threat_mps: float = 0.1,
    ) -> None:
        from hybridnav.policy.memory import MEMORY_FEATURES, TargetMemory

        if not config.observation.memory:
            raise ValueError("MemorySeeker acts on the memory observation: set observation.memory")
        self.cfg = config
        self.mem = TargetMemory(1, beam_angles, config.lidar.max_range_m, float(np.radians(config.camera.hfov_deg)))
        self.nf = MEMORY_FEATURES
        self.a = self.mem.angles
        self.k = len(self.a)
        # the rules' distances were tuned for a round robot with its LiDAR at the centre; another body (a polygon,
        # a LiDAR off the centre) reads each return as that robot would: its gap to the body plus that radius
        body, lc = config.robot, config.lidar
        self._body = body if body.footprint is not None or lc.mount_x_m or lc.mount_y_m else None
        self._mount = (lc.mount_x_m, lc.mount_y_m)
        self.max_r = config.lidar.max_range_m
        self.spin_s = spin_s
        self.search = np.radians(search_heading_deg)
        self.cone = np.radians(target_cone_deg)
        self.influence = influence_m
        self.threat_m = threat_m
        self.threat_step_m = threat_mps * config.dt_s

    #: the radius (m) of the round robot the rules were tuned for (the TurtleBot3 Burger's)
    ROUND_RADIUS_M = 0.105

    def _as_round(self, ranges: np.ndarray) -> np.ndarray:
        """Ranges (N, k, m from the LiDAR) as the tuned round robot would read them: the gap between each return
        and this robot's body plus :attr:`ROUND_RADIUS_M`; no returns stay at the maximum range."""
        if self._body is None:
            return ranges
        a = self.a[None, :]
        pts = np.stack([self._mount[0] + ranges * np.cos(a), self._mount[1] + ranges * np.sin(a)], axis=-1)
        eq = self._body.distance_to(pts) + self.ROUND_RADIUS_M
        return np.where(ranges >= 0.97 * self.max_r, ranges, np.minimum(eq, self.max_r))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Normalized actions (N, 2) (Eq. 1) for observations (N, obs_dim) with the memory entries last."""
        o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        k, a = self.k, self.a
        col = o[:, 0]
        ranges = self._as_round(o[:, 1 : 1 + k] * self.max_r)
        prev = self._as_round(o[:, -(self.nf + k) : -self.nf] * self.max_r)
        mem = o[:, -self.nf :]
        visible = np.abs(col) <= 1.0
        known = mem[:, 0] > 0.5
        mx, my = mem[:, 1] * self.max_r, mem[:, 2] * self.max_r
        bearing = np.where(visible, self.mem.bearing(np.clip(col, -1, 1)), np.arctan2(my, mx))
        bearing = np.where(known | visible, bearing, self.search)
        dist = np.where(known, np.hypot(mx, my), np.inf)
        spin = ~known & ~visible & (mem[:, 4] * self.mem.episode_s < self.spin_s)
        diff = wrap_angles(a[None, :] - bearing[:, None])
        cone = self.cone
        if self._body is not None:
            # close up the target fills more than the cone: its returns (a 0.2 m object) are no obstacle either,
            # or a longer body could never bring its centre within the reach radius
            cone = np.maximum(self.cone, np.arctan2(0.2, np.maximum(dist, 1e-6)))[:, None]
        is_target = (known | visible)[:, None] & (np.abs(diff) < cone) & (ranges >= dist[:, None] - 0.25)
        close = (ranges < self.influence) & ~is_target
        push = np.where(close, 0.25 * (1.0 / np.maximum(ranges, 0.05) - 1.0 / self.influence), 0.0)
        # pass an obstacle on the target's side: the tangent of each close return, turned towards the target
        side = np.where(diff < 0, 1.0, -1.0)
        tang = a[None, :] + side * (np.pi / 2)
        seek = (known | visible)[:, None]
        fx = np.cos(bearing) - np.sum(push * np.cos(a), axis=1) + np.sum(seek * push * np.cos(tang), axis=1)
        fy = np.sin(bearing) - np.sum(push * np.sin(a), axis=1) + np.sum(seek * push * np.sin(tang), axis=1)
        heading = np.arctan2(fy, fx)
        w = np.clip(2.0 * heading / np.pi * 1.6, -1.0, 1.0)
        front = (np.abs(a) < np.radians(30))[None, :] & ~is_target
        front_min = np.where(front, ranges, self.max_r).min(axis=1)
        speed = np.maximum(0.0, np.cos(heading)) * np.minimum(1.0, front_min / 0.4)
        speed = np.where(np.abs(heading) > np.radians(60), 0.0, speed)
        speed = np.where(spin, 0.0, speed)
        w = np.where(spin, 1.0, w)
        # an obstacle closing in from behind: flee straight away from the nearest one
        threat = (
            (ranges < self.threat_m)
            & (prev - ranges > self.threat_step_m)
            & (np.abs(a) > np.pi / 2)[None, :]
            & (prev < 0.97 * self.max_r)
        )
        fleeing = threat.any(axis=1)
        if fleeing.any():
            j = np.where(threat, ranges, np.inf).argmin(axis=1)
            away = wrap_angles(a[j] + np.pi)
            w = np.where(fleeing, np.clip(2.0 * away / np.pi * 1.6, -1.0, 1.0), w)
            speed = np.where(fleeing, np.where(np.abs(away) < np.pi / 2, 1.0, 0.3), speed)
        vmin, vmax = self.cfg.robot.min_v_mps, self.cfg.robot.max_v_mps
        v = speed * vmax
        return np.stack([2.0 * (v - vmin) / (vmax - vmin) - 1.0, w], axis=1).astype(np.float32)
