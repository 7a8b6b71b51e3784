"""Gymnasium environments: :class:`NavEnv` (one robot) and :class:`NavVectorEnv` (N robots, one process).

Both run the same compiled kernels (:class:`~hybridnav.sim.engine.BatchSim`), so a vector env with seed s
reproduces N single envs seeded s, s+1, ..., s+N-1 step for step.

* Observation: ``Box`` float32, the paper's Eq. 3 ``[Target, scan_1 .. scan_k]`` by default
  (see :class:`~hybridnav.envs.config.ObservationConfig`).
* Action: ``Box([-1, -1], [1, 1])``: normalized (v, w), scaled to the robot's limits (Eq. 1).
* Reward: the paper's terms (:class:`~hybridnav.envs.config.RewardConfig`), each reported in ``info``.
* Episode: ends on reaching the target (``info["success"]``) or a collision (``info["collision"]``);
  truncated after ``info["step_limit"]`` steps: ``task.max_steps`` when the config or the map sets it (map1-3:
  500), else from the episode's shortest path L: ``ceil((2 L / v_max + 30 s) / dt)``
  (:meth:`~hybridnav.sim.config.TaskConfig.step_limit`; L by A* on the static map, as for SPL).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from hybridnav.envs.config import EnvConfig, make_env_config
from hybridnav.geometry import between_all
from hybridnav.latency import LagLines
from hybridnav.policy.memory import TargetMemory, memory_size
from hybridnav.sim.batch import TERM_NAMES as _TERMS
from hybridnav.sim.engine import BatchSim
from hybridnav.world.maps import WorldMap
from hybridnav.world.registry import load_map


def resolve_config(config: EnvConfig | Mapping[str, Any] | None, overrides: Mapping[str, Any]) -> EnvConfig:
    """Apply defaults, the map's suggested defaults (``env_defaults`` in its YAML), then the user's values."""
    if isinstance(config, EnvConfig):
        return make_env_config(config, **overrides)
    first = make_env_config(config, **overrides)
    world = load_map(first.map)
    return make_env_config(config, map_defaults=world.env_defaults, **overrides)


def observation_space(sim: BatchSim) -> spaces.Box:
    """The single-env observation space of ``sim`` (bounds per entry, see ObservationConfig)."""
    cfg = sim.config
    low = np.zeros(sim.obs_dim, dtype=np.float32)
    high = np.ones(sim.obs_dim, dtype=np.float32)
    absent = cfg.observation.target_absent_value
    low[0] = min(-1.0, absent)
    high[0] = max(1.0, absent)
    col = 1 + cfg.lidar.beams
    if cfg.observation.target_flag:
        col += 1
    if cfg.observation.goal:
        low[col + 1] = -1.0
        col += 2
    if cfg.observation.last_action:
        low[col : col + 2] = -1.0
    if cfg.observation.memory:
        k = cfg.lidar.beams
        low = np.concatenate([low, np.zeros(k, dtype=np.float32), np.array([0, -1, -1, 0, 0], dtype=np.float32)])
        high = np.concatenate([high, np.ones(memory_size(k), dtype=np.float32)])
    return spaces.Box(low=low, high=high, dtype=np.float32)


def make_memory(sim: BatchSim) -> TargetMemory | None:
    """The target memory of ``sim``'s robots when its observation asks for one."""
    cfg = sim.config
    if not cfg.observation.memory:
        return None
    return TargetMemory(sim.num_envs, sim.angles, cfg.lidar.max_range_m, float(np.radians(cfg.camera.hfov_deg)))


ACTION_SPACE = spaces.Box(low=-1.0, high=1.0, shape=(2,), dtype=np.float32)


class DelayLines:
    """Per-env latency for :class:`NavVectorEnv` (:class:`~hybridnav.sim.config.DelayConfig`): the lags of
    :class:`hybridnav.latency.LagLines`, drawn by each env's own generator at the start of every episode, and its
    late periods drawn each step."""

    def __init__(self, n: int, config: Any, obs_dim: int) -> None:
        self.cfg = config
        self.lines = LagLines(n, config.max_sense_steps, config.max_act_steps, obs_dim)

    def restart(self, mask: np.ndarray, first_obs: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """New episodes where ``mask``: new lags, the history holding only ``first_obs``, no command on its way."""
        sense, act = self.lines.sense.copy(), self.lines.act.copy()
        for i in np.flatnonzero(mask):
            sense[i] = rngs[i].integers(0, self.cfg.max_sense_steps + 1)
            act[i] = rngs[i].integers(0, self.cfg.max_act_steps + 1)
        self.lines.restart(mask, first_obs, sense, act)

    def actuated(self, actions: np.ndarray) -> np.ndarray:
        """The actions that reach the wheels now, given the ones just chosen (N, 2)."""
        return self.lines.actuated(actions)

    def sensed(self, obs: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        """The observations the policy gets now (N, D), given the ones just taken."""
        p = self.cfg.jitter_prob
        late = np.array([r.random() < p for r in rngs], dtype=np.bool_) if p > 0 else None
        return self.lines.sensed(obs, late)


class NavVectorEnv(VectorEnv):  # type: ignore[misc]
    """N robots stepped together by one kernel call; Gymnasium's ``VectorEnv`` with same-step autoreset.

    When env i ends, the returned observation is already the first of its next episode; the last one is
    ``infos["final_obs"][i]`` and its diagnostics ``infos["final_info"]`` (masks ``_final_obs``, ``_final_info``).
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_fps": 10,
    }

    def __init__(
        self,
        num_envs: int = 16,
        config: EnvConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        world: WorldMap | None = None,
        **overrides: Any,
    ) -> None:
        self.config = resolve_config(config, overrides)
        self.sim = BatchSim(num_envs, self.config, world=world)
        self.num_envs = num_envs
        #: the target memory appended to the observation (``observation.memory``), else None
        self.memory = make_memory(self.sim)
        #: the per-episode latency (``delay``), else None
        self.delay: DelayLines | None = None
        if self.config.delay.active:
            dim = self.sim.obs_dim + (self.memory.size if self.memory else 0)
            self.delay = DelayLines(num_envs, self.config.delay, dim)
        self.single_observation_space = observation_space(self.sim)
        self.single_action_space = ACTION_SPACE
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None")
        self.render_mode = render_mode
        self._rngs: list[np.random.Generator] = []
        self._renderer: Any = None
        self._paths: Any = None  # shortest paths on the map (built when first needed)
        #: each env's shortest path (m) from its start to the reach circle this episode, when the step limit needed
        #: it (NaN otherwise)
        self.path_m = np.full(num_envs, np.nan)

    # -------------------------------------------------------------------------------------------- API

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs; an int ``seed`` seeds env i with ``seed + i`` (as Gymnasium's vector envs do)."""
        n = self.num_envs
        if seed is None and self._rngs:
            self.sim.episodes += 1
        else:
            seeds = [None if seed is None else seed + i for i in range(n)] if not isinstance(seed, list) else seed
            if len(seeds) != n:
                raise ValueError(f"reset got {len(seeds)} seeds for {n} envs")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
            self.sim.keys[:] = [int(r.integers(0, 2**63 - 1)) for r in self._rngs]
            self.sim.episodes[:] = 0
        self.sim.reset_envs(np.ones(n, dtype=np.bool_))
        self.path_m[:] = np.nan
        self.update_limits(np.arange(n))
        if self._renderer is not None:
            self._renderer.reset()
        everyone = np.ones(n, dtype=np.bool_)
        obs = self.restart_memory(everyone)
        if self.delay is not None:
            self.delay.restart(everyone, obs, self._rngs)
        return obs, self.sim.info_arrays()

    def observations(self) -> np.ndarray:
        """This period's observations (N, obs_dim): the simulator's, with the memory features when configured."""
        if self.memory is None:
            return self.sim.obs.copy()
        return np.concatenate([self.sim.obs, self.memory.features()], axis=1)

    def restart_memory(self, mask: np.ndarray) -> np.ndarray:
        """Forget the memory of the envs where ``mask`` (their episodes just began), take their first sighting,
        and return the observations of all envs."""
        if self.memory is not None:
            self.memory.reset(self.sim.obs, mask)
        return self.observations()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        sim = self.sim
        before = sim.poses.copy() if self.memory is not None else None
        if self.delay is not None:
            actions = self.delay.actuated(np.asarray(actions, dtype=np.float64))
        sim.step(actions)
        if self.memory is not None:
            self.memory.step(sim.obs, between_all(before, sim.poses), self.config.dt_s)  # type: ignore[arg-type]
        obs = self.observations()
        if self.delay is not None:
            obs = self.delay.sensed(obs, self._rngs)
        rewards = sim.reward.copy()
        terminated = sim.terminated.copy()
        truncated = sim.truncated.copy()
        infos = sim.info_arrays()
        done = terminated | truncated
        if done.any():
            final_obs = np.zeros_like(obs)
            final_obs[done] = obs[done]
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done
            infos["final_info"] = {k: v for k, v in infos.items() if k not in ("final_obs", "_final_obs")}
            infos["_final_info"] = done
            sim.episodes[done] += 1
            sim.reset_envs(done)
            self.path_m[done] = np.nan
            self.update_limits(np.flatnonzero(done))
            if self._renderer is not None:
                self._renderer.on_reset(np.flatnonzero(done))
            fresh = self.restart_memory(done)
            obs[done] = fresh[done]
            if self.delay is not None:
                self.delay.restart(done, fresh, self._rngs)
        if self._renderer is not None:
            self._renderer.record()
        return obs, rewards, terminated, truncated, infos

    def update_limits(self, idx: np.ndarray) -> None:
        """Set the step limit of the episodes just started in envs ``idx`` from their shortest paths (nothing to do
        when ``task.max_steps`` is set)."""
        task = self.config.task
        if task.max_steps is not None or len(idx) == 0:
            return
        sim = self.sim
        paths = self.shortest_paths()
        path_m = [paths.to_reach(sim.poses[i], sim.tgt[i, :2], task.reach_radius_m) for i in idx]
        self.path_m[idx] = path_m
        sim.set_limits(
            idx, np.array([task.step_limit(m, self.config.robot.max_v_mps, self.config.dt_s) for m in path_m])
        )

    def shortest_paths(self) -> Any:
        """The shortest-path planner of this env's static map and robot
        (:class:`~hybridnav.planning.shortest.ShortestPaths`, built once)."""
        if self._paths is None:
            from hybridnav.planning.shortest import ShortestPaths

            self._paths = ShortestPaths(self.sim.world, self.config.robot.radius_m)
        return self._paths

    def render(self) -> Any:
        """Top-down RGB view of env 0 (map, robot, rays, target, trail) with its camera frame inset."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        return self.renderer.draw(0)

    @property
    def renderer(self) -> Any:
        if self._renderer is None:
            from hybridnav.envs.render import TopDownRenderer

            self._renderer = TopDownRenderer(self.sim)
        return self._renderer

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None


class NavEnv(gym.Env[np.ndarray, np.ndarray]):  # type: ignore[misc]
    """One robot navigating to a target object; see the module docstring.

    ``reset(options={"start": (x, y, theta), "goal": (x, y)})`` places the robot and/or the target (map frame,
    m, rad) instead of drawing them; a position inside an obstacle is a ``ValueError``.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        world: WorldMap | None = None,
        **overrides: Any,
    ) -> None:
        self._vec = NavVectorEnv(1, config, render_mode=None, world=world, **overrides)
        self.config = self._vec.config
        self.sim = self._vec.sim
        self.observation_space = self._vec.single_observation_space
        self.action_space = ACTION_SPACE
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None")
        self.render_mode = render_mode
        self._renderer: Any = None
        self._needs_reset = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        sim = self.sim
        if seed is not None or sim.keys[0] == 0:
            sim.keys[0] = int(self.np_random.integers(0, 2**63 - 1))
            sim.episodes[0] = 0
        else:
            sim.episodes[0] += 1
        sim.reset_envs(np.ones(1, dtype=np.bool_))
        if options:
            unknown = set(options) - {"start", "goal"}
            if unknown:
                raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: 'start', 'goal'")
            sim.place(0, options.get("start"), options.get("goal"))
        self._vec.path_m[0] = np.nan
        self._vec.update_limits(np.zeros(1, dtype=np.int64))
        self._needs_reset = False
        if self._renderer is not None:
            self._renderer.reset()
        obs = self._vec.restart_memory(np.ones(1, dtype=np.bool_))
        if self._vec.delay is not None:
            self._vec.delay.restart(np.ones(1, dtype=np.bool_), obs, [self.np_random])
        return obs[0], self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        a = np.asarray(action, dtype=np.float64).reshape(1, 2)
        sim = self.sim
        memory = self._vec.memory
        before = sim.poses.copy() if memory is not None else None
        delay = self._vec.delay
        if delay is not None:
            a = delay.actuated(a)
        sim.step(a)
        if memory is not None:
            memory.step(sim.obs, between_all(before, sim.poses), self.config.dt_s)  # type: ignore[arg-type]
        terminated = bool(sim.terminated[0])
        truncated = bool(sim.truncated[0])
        self._needs_reset = terminated or truncated
        if self._renderer is not None:
            self._renderer.record()
        obs = self._vec.observations()
        if delay is not None:
            obs = delay.sensed(obs, [self.np_random])
        return obs[0], float(sim.reward[0]), terminated, truncated, self._info()

    def continue_episode(self) -> None:
        """Go on stepping after the episode ended (a soak's robot lives on after reaching the target or touching
        something): the end's flags are cleared and the next :meth:`step` continues from the state as it is."""
        sim = self.sim
        for flags in (sim.terminated, sim.truncated, sim.success, sim.collision):
            flags[0] = False
        self._needs_reset = False

    def _info(self) -> dict[str, Any]:
        sim = self.sim
        tb = sim.tbox[0]
        seen = bool(tb[0] >= 0)
        info: dict[str, Any] = {name: float(sim.terms[0, j]) for j, name in enumerate(_TERMS)}
        info.update(
            pose=sim.poses[0].copy(),
            velocity=sim.vels[0].copy(),
            goal=sim.tgt[0, :2].copy(),
            goal_distance=float(np.hypot(sim.tgt[0, 0] - sim.poses[0, 0], sim.tgt[0, 1] - sim.poses[0, 1])),
            min_range=float(sim.min_range[0]),
            success=bool(sim.success[0]),
            collision=bool(sim.collision[0]),
            target_visible=seen,
            target_column=float((tb[2] - tb[0]) / 2.0 + tb[0]) if seen else -1.0,
            target_bbox=tb.copy(),
            time_s=float(sim.times[0]),
            episode_step=int(sim.steps[0]),
            step_limit=int(sim.limits[0]),
        )
        if np.isfinite(self._vec.path_m[0]):  # known when the step limit came from it
            info["shortest_path_m"] = float(self._vec.path_m[0])
        if sim.frames is not None:
            info["frame"] = sim.frames[0].copy()
        return info

    def render(self) -> np.ndarray | None:
        """Top-down RGB view (map, robot, rays, target, trail) with the camera frame inset."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from hybridnav.envs.render import TopDownRenderer

            self._renderer = TopDownRenderer(self.sim)
            self._renderer.reset()
        frame: np.ndarray = self._renderer.draw(0)
        return frame

    def shortest_paths(self) -> Any:
        """The shortest-path planner of this env's static map and robot (shared with the step-limit rule)."""
        return self._vec.shortest_paths()

    def camera_frame(self) -> np.ndarray:
        """The robot's camera frame (H, W, 3) uint8 now."""
        return self.sim.render_camera(0)
