"""Configuration of the navigation environments: :class:`EnvConfig` and its parts live in
:mod:`hybridnav.sim.config` (the simulator reads them); this module gives them to env users, with YAML parsing and
the typed steps every run's env is composed of.

An env is composed in one order everywhere (evaluation runs, training, exploration, the simulated robot): the map's
env (:func:`map_env_config`: the defaults, then the map's ``env_defaults``), the robot profile (:func:`with_profile`),
the LiDAR beams the method observes (:func:`with_beams`), then what the caller adds: conditions
(:func:`with_acceleration`), a step limit (:func:`with_max_steps`), a latency randomization, and last the user's
own settings, parsed from YAML and merged at every depth by :func:`hybridnav.config.merge` (:func:`with_settings`).
Each step takes an :class:`EnvConfig` and returns one; none of them passes nested mappings on.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from hybridnav.config import ConfigError, from_mapping, merge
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
)


def env_config_from_yaml(text: str) -> EnvConfig:
    """Parse an :class:`EnvConfig` from YAML text (unknown keys are errors that name the close matches)."""
    import yaml

    data = yaml.safe_load(text) or {}
    return from_mapping(EnvConfig, data)


def map_env_config(map_name: str) -> EnvConfig:
    """The env of ``map_name``: the defaults, then the settings its YAML suggests (``env_defaults``, e.g. map1-3's
    500-step limit)."""
    from hybridnav.world.registry import load_map

    return make_env_config(None, map_defaults=load_map(map_name).env_defaults, map=map_name)


def with_profile(env: EnvConfig, robot: str | None) -> EnvConfig:
    """``env`` with a robot profile's body, LiDAR, camera and control period (a shipped profile's name or a YAML
    file, :func:`hybridnav.robot.load_profile`), its LiDAR beam count left as it is (each method chooses its own);
    ``env`` itself for None."""
    from hybridnav.robot import profile_settings

    return merge(env, profile_settings(robot))


def with_beams(env: EnvConfig, beams: int) -> EnvConfig:
    """``env`` with a LiDAR of ``beams`` ranges (its other settings kept)."""
    return replace(env, lidar=replace(env.lidar, beams=beams))


def with_lidar_noise(env: EnvConfig, noise_std_m: float) -> EnvConfig:
    """``env`` with Gaussian LiDAR range noise of ``noise_std_m`` (m, one standard deviation)."""
    return replace(env, lidar=replace(env.lidar, noise_std_m=noise_std_m))


def with_acceleration(env: EnvConfig, limits: tuple[float, float] | None) -> EnvConfig:
    """``env`` with the base's acceleration limits (m/s^2, rad/s^2); ``env`` itself for None."""
    if limits is None:
        return env
    return replace(env, robot=replace(env.robot, acc_lim_v_mps2=limits[0], acc_lim_w_radps2=limits[1]))


def with_max_steps(env: EnvConfig, max_steps: int | None) -> EnvConfig:
    """``env`` with episodes truncated after ``max_steps`` control steps; ``env`` itself for None."""
    if max_steps is None:
        return env
    return replace(env, task=replace(env.task, max_steps=max_steps))


def with_settings(env: EnvConfig, settings: Mapping[str, Any] | None, where: str) -> EnvConfig:
    """``env`` with a user's settings (a mapping of :class:`EnvConfig`'s sections, as YAML gives them) merged at
    every depth: ``{"lidar": {"noise_std_m": 0.01}}`` keeps the other LiDAR settings. The map is the run's own
    (``where`` names the place that sets it) and is refused here."""
    if settings and "map" in settings:
        raise ConfigError(f"{where}: the env settings may not set the map ({settings['map']!r}); choose it with --map")
    return merge(env, settings)


def robot_env_config(map_name: str, robot: str | None, beams: int) -> EnvConfig:
    """The env of ``robot`` (a profile; None: the default TurtleBot3 Burger) on ``map_name`` observing ``beams``
    LiDAR ranges: :func:`map_env_config`, :func:`with_profile`, :func:`with_beams`."""
    return with_beams(with_profile(map_env_config(map_name), robot), beams)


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
    "map_env_config",
    "robot_env_config",
    "with_acceleration",
    "with_beams",
    "with_lidar_noise",
    "with_max_steps",
    "with_profile",
    "with_settings",
]
