"""Gymnasium environments; importing this package registers their ids (``hybridnav/Map2-v0`` ...)."""

from __future__ import annotations

from hybridnav.envs.nav import NavEnv, NavVectorEnv
from hybridnav.sim.config import EnvConfig, ObservationConfig, RewardConfig, TaskConfig

ENV_IDS = {
    "hybridnav/Map1-v0": {"map": "map1"},
    "hybridnav/Map2-v0": {"map": "map2"},
    "hybridnav/Map3-v0": {"map": "map3"},
    "hybridnav/Nav-v0": {},
}


def register_envs() -> None:
    """Register the hybridnav ids with Gymnasium (idempotent); ``Nav-v0`` takes any map and options."""
    import gymnasium as gym

    for env_id, kwargs in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="hybridnav.envs.nav:NavEnv",
            vector_entry_point="hybridnav.envs.nav:NavVectorEnv",
            kwargs=dict(kwargs),
            disable_env_checker=False,
        )


__all__ = [
    "ENV_IDS",
    "EnvConfig",
    "NavEnv",
    "NavVectorEnv",
    "ObservationConfig",
    "RewardConfig",
    "TaskConfig",
    "register_envs",
]

register_envs()
