"""The one merge of env settings: overrides apply at every depth, and the merged settings build the same EnvConfig
as applying each layer to the config in turn."""

from __future__ import annotations

from hybridnav.config import merge
from hybridnav.robot import profile_env_overrides
from hybridnav.sim.config import EnvConfig, with_overrides


def test_overrides_merge_at_every_depth_and_replace_what_is_not_a_mapping() -> None:
    base = {"lidar": {"beams": 360, "noise_std_m": 0.01}, "task": {"max_steps": 500}, "frames": False}
    out = with_overrides(base, {"lidar": {"beams": 24}, "frames": True, "delay": {"max_sense_steps": 2}})
    assert out == {
        "lidar": {"beams": 24, "noise_std_m": 0.01},
        "task": {"max_steps": 500},
        "frames": True,
        "delay": {"max_sense_steps": 2},
    }
    assert base["lidar"]["beams"] == 360  # the inputs are not changed
    deep = with_overrides({"a": {"b": {"c": 1, "d": 2}}}, {"a": {"b": {"c": 3}}})
    assert deep == {"a": {"b": {"c": 3, "d": 2}}}
    assert with_overrides({"lidar": {"beams": 360}}, {"lidar": None}) == {"lidar": None}


def test_merged_layers_build_what_the_layers_build_one_after_another() -> None:
    layers = [
        profile_env_overrides("limo"),
        {"robot": {"acc_lim_v_mps2": 2.5, "acc_lim_w_radps2": 3.2}},
        {"task": {"max_steps": 300}},
        {"map": "map2", "lidar": {"beams": 24}},
    ]
    merged: dict = {}
    stepwise = EnvConfig()
    for layer in layers:
        merged = with_overrides(merged, layer)
        stepwise = merge(stepwise, layer)
    assert merge(EnvConfig(), merged) == stepwise
    assert stepwise.robot.acc_lim_v_mps2 == 2.5 and stepwise.lidar.beams == 24 and stepwise.lidar.max_range_m == 8.0
