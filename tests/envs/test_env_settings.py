"""The typed steps an env is composed of (:mod:`hybridnav.envs.config`): each sets what it names and keeps the
rest, later steps win, and the chain builds what merging the same settings as mappings builds."""

from __future__ import annotations

import pytest

from hybridnav.config import ConfigError, merge
from hybridnav.envs.config import (
    EnvConfig,
    map_env_config,
    robot_env_config,
    with_acceleration,
    with_beams,
    with_max_steps,
    with_profile,
    with_settings,
)
from hybridnav.robot import load_profile


def test_the_map_env_takes_the_map_suggested_settings_over_the_defaults() -> None:
    assert map_env_config("map1").task.max_steps == 500
    assert map_env_config("turtlebot3_world").task.max_steps == 1000
    env = map_env_config("map2")
    assert env.map == "map2" and env.lidar == EnvConfig().lidar and env.robot == EnvConfig().robot


def test_a_profile_sets_its_robot_and_sensors_and_leaves_the_beam_count_to_the_method() -> None:
    base = with_beams(map_env_config("map2"), 60)
    limo = with_profile(base, "limo")
    prof = load_profile("limo")
    assert limo.robot.name == "limo" and limo.lidar.max_range_m == prof["lidar"]["max_range_m"] == 8.0
    assert limo.camera.hfov_deg == prof["camera"]["hfov_deg"] and limo.lidar.beams == 60
    assert limo.task == base.task and limo.reward == base.reward
    assert with_profile(base, None) is base
    assert robot_env_config("map2", "limo", 60) == limo


def test_each_step_sets_what_it_names_and_keeps_the_rest() -> None:
    env = with_settings(map_env_config("map1"), {"lidar": {"noise_std_m": 0.02}}, "test")
    assert env.lidar.noise_std_m == 0.02 and env.lidar.beams == EnvConfig().lidar.beams
    acc = with_acceleration(env, (2.5, 3.2))
    assert (acc.robot.acc_lim_v_mps2, acc.robot.acc_lim_w_radps2) == (2.5, 3.2)
    assert acc.robot.max_v_mps == env.robot.max_v_mps and acc.lidar == env.lidar
    assert with_acceleration(env, None) is env and with_max_steps(env, None) is env
    assert with_max_steps(env, 77).task.max_steps == 77 and with_max_steps(env, 77).task.reach_radius_m == 0.3
    # the user's settings come last and win
    last = with_settings(with_max_steps(env, 77), {"task": {"max_steps": 9}}, "test")
    assert last.task.max_steps == 9


def test_the_typed_chain_builds_what_the_same_settings_merged_as_mappings_build() -> None:
    """The reference: every layer as the mapping it would be in YAML, merged one after the other into the
    defaults by the one mapping merge."""
    prof = dict(load_profile("limo"))
    prof["lidar"] = {k: v for k, v in prof["lidar"].items() if k != "beams"}
    layers = [
        {"map": "map3", "task": {"max_steps": 500}},  # map3's env_defaults
        prof,
        {"lidar": {"beams": 36}},
        {"robot": {"acc_lim_v_mps2": 2.5, "acc_lim_w_radps2": 3.2}},
        {"task": {"max_steps": 300}},
        {"lidar": {"noise_std_m": 0.01}, "delay": {"max_sense_steps": 2}},
    ]
    want = EnvConfig()
    for layer in layers:
        want = merge(want, layer)
    got = with_max_steps(with_acceleration(robot_env_config("map3", "limo", 36), (2.5, 3.2)), 300)
    got = with_settings(got, layers[-1], "test")
    assert got == want


def test_settings_may_not_change_the_map_and_unknown_keys_name_the_close_ones() -> None:
    with pytest.raises(ConfigError, match="may not set the map"):
        with_settings(EnvConfig(), {"map": "map3"}, "env_overrides")
    with pytest.raises(ConfigError, match="beams"):
        with_settings(EnvConfig(), {"lidar": {"beam": 3}}, "env_overrides")
