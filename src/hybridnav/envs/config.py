"""Configuration of the navigation environments: :class:`EnvConfig` and its parts live in
:mod:`hybridnav.sim.config` (the simulator reads them); this module gives them to env users, with YAML parsing."""

from __future__ import annotations

from hybridnav.config import from_mapping
from hybridnav.sim.config import (
    REWARD_SCHEMES,
    BodyConfig,
    CameraConfig,
    DelayConfig,
    EnvConfig,
    LidarConfig,
    ObservationConfig,
    RewardConfig,
    TargetConfig,
    TaskConfig,
    make_env_config,
    with_overrides,
)


def env_config_from_yaml(text: str) -> EnvConfig:
    """Parse an :class:`EnvConfig` from YAML text (unknown keys are errors that name the close matches)."""
    import yaml

    data = yaml.safe_load(text) or {}
    return from_mapping(EnvConfig, data)


__all__ = [
    "REWARD_SCHEMES",
    "BodyConfig",
    "CameraConfig",
    "DelayConfig",
    "EnvConfig",
    "LidarConfig",
    "ObservationConfig",
    "RewardConfig",
    "TargetConfig",
    "TaskConfig",
    "env_config_from_yaml",
    "make_env_config",
    "with_overrides",
]
