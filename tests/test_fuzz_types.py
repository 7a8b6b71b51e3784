"""Every field of every format given any YAML type (the typed config checker). See :mod:`fuzzing` for the property."""

from __future__ import annotations

import copy
import math
import pathlib
from typing import Any

import numpy as np
import pytest
import yaml

from fuzzing import CASES, DATA, _expect_ours, _paths, _use_profile, _use_world

TYPED_VALUES: list[Any] = [
    None,
    True,
    0,
    -1,
    10**30,
    1e308,
    -1e308,
    math.nan,
    math.inf,
    "text",
    [],
    [1.0, 2.0],
    {},
    {"key": 1},
]


def _typed_mutations(tree: Any) -> list[Any]:
    """``tree`` with each field (the first item of each list stands for the others) replaced by each of
    :data:`TYPED_VALUES` in turn."""
    out = []
    for path in _paths(tree):
        if not path or any(isinstance(k, int) and k > 0 for k in path):
            continue
        for v in TYPED_VALUES:
            t = copy.deepcopy(tree)
            parent = t
            for k in path[:-1]:
                parent = parent[k]
            parent[path[-1]] = copy.deepcopy(v)
            out.append(t)
    return out


def _world_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.world.registry import load_map

    path = folder / "world.yaml"
    path.write_text(yaml.safe_dump(tree))
    world = _expect_ours(load_map, str(path))
    if world is not None:
        _expect_ours(_use_world, world)


def _profile_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.robot import load_profile

    path = folder / "bot.yaml"
    path.write_text(yaml.safe_dump(tree))
    profile = _expect_ours(load_profile, str(path))
    if profile is not None:
        _expect_ours(_use_profile, profile)


def _train_config_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.config import load_config
    from hybridnav.learning.config import TrainConfig

    path = folder / "c.yaml"
    path.write_text(yaml.safe_dump(tree))
    _expect_ours(load_config, TrainConfig, str(path), {}, "training config")


def _env_config_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.envs.nav import NavEnv

    env = _expect_ours(NavEnv, tree)
    if env is not None:
        _expect_ours(lambda: (env.reset(seed=0), env.step(np.zeros(2))))


def _ros_map_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.world.maps import load_ros_map

    (folder / "m.pgm").write_bytes(b"P5\n4 3\n255\n" + bytes(range(0, 240, 20)))
    (folder / "m.yaml").write_text(yaml.safe_dump(tree))
    grid = _expect_ours(load_ros_map, folder / "m.yaml")
    if grid is not None:
        assert np.isfinite(grid.resolution) and grid.resolution > 0
        assert all(math.isfinite(v) for v in grid.extent())


def _sweep_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.learning.sweep import load_sweep

    path = folder / "s.yaml"
    path.write_text(yaml.safe_dump(tree))
    got = _expect_ours(load_sweep, path)
    if got is not None:
        assert got.trials >= 1 and got.minutes > 0 and got.space


ROS_MAP_YAML = {
    "image": "m.pgm",
    "resolution": 0.05,
    "origin": [-1.0, -1.0, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}


SWEEP_YAML = {
    "base": {"map": "map1", "method": "sac", "steps": 2000},
    "space": {"learning_rate": {"loguniform": [1e-4, 1e-3]}, "batch_size": {"choice": [64, 128]}},
    "trials": 3,
    "minutes": 5.0,
}


def _typed_formats() -> dict[str, tuple[Any, Any]]:
    from hybridnav.config import to_dict
    from hybridnav.learning.config import TrainConfig
    from hybridnav.sim.config import EnvConfig

    profiles = DATA.parents[1] / "profiles"
    return {
        "world YAML map2": (yaml.safe_load((DATA / "map2.yaml").read_text()), _world_case),
        "world YAML irsim_world": (yaml.safe_load((DATA / "irsim_world.yaml").read_text()), _world_case),
        "robot profile limo": (yaml.safe_load((profiles / "limo.yaml").read_text()), _profile_case),
        "train config": (to_dict(TrainConfig()), _train_config_case),
        "env config": ({**to_dict(EnvConfig()), "map": "map1", "task": {"max_steps": 5}}, _env_config_case),
        "ROS map YAML": (ROS_MAP_YAML, _ros_map_case),
        "sweep config": (SWEEP_YAML, _sweep_case),
    }


@pytest.mark.parametrize("fmt", list(_typed_formats()))
def test_every_field_of_every_format_takes_any_yaml_type_without_a_traceback(fmt: str, tmp_path: pathlib.Path) -> None:
    """Each field of each file format, given each YAML type and out-of-range numbers: a loaded, working object
    or the project's own one-line error, never another exception."""
    good, case = _typed_formats()[fmt]
    case(good, tmp_path)  # the unmutated file loads
    cases = _typed_mutations(good)
    assert len(cases) >= 5 * len(TYPED_VALUES)
    for tree in cases:
        CASES[f"by type: {fmt}"] += 1
        case(tree, tmp_path)
