"""Adapter: the native vector env as a Stable-Baselines3 / SBX ``VecEnv`` (needs ``stable-baselines3``).

SB3's conventions: ``reset()`` returns observations only; ``step_wait()`` returns (obs, rewards, dones, infos)
with a list of per-env info dicts; an ended env is reset at once, its last observation in
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` set on truncation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from hybridnav.envs.config import EnvConfig
from hybridnav.envs.nav import NavVectorEnv

_SCALAR_INFO = (
    "r_dis",
    "r_angle",
    "r_action",
    "r_scan",
    "r_progress",
    "r_terminal",
    "goal_distance",
    "min_range",
    "success",
    "collision",
    "target_visible",
    "time_s",
    "episode_step",
)


class SB3VecEnv(VecEnv):  # type: ignore[misc]
    """``NavVectorEnv`` behind SB3's ``VecEnv`` interface (one process, all envs stepped by one kernel call)."""

    def __init__(
        self,
        num_envs: int = 16,
        config: EnvConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.venv = NavVectorEnv(num_envs, config, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = self._seeds
        seed = seeds[0] if all(s is not None for s in seeds) else None
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        assert self._actions is not None, "step_async must come before step_wait"
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        src = info.get("final_info", info)
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            d = {k: (src if dones[i] else info)[k][i].item() for k in _SCALAR_INFO}
            if dones[i]:
                d["terminal_observation"] = info["final_obs"][i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                d["is_success"] = bool(src["success"][i])
            infos.append(d)
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        fn = getattr(self.venv, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.venv.renderer.draw(i) for i in range(self.num_envs)]
