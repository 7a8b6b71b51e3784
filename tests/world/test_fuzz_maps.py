"""World YAML, ROS map YAML and PGM files, fuzzed. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CASES, DATA, _bytes_mutations, _expect_ours, _mutate, _use_world


@pytest.mark.parametrize("name", ["map1", "map2", "map3", "irsim_world"])
@given(data=st.data())
def test_world_yaml_fuzz(name: str, data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.world.registry import load_map

    CASES["world YAML"] += 1
    good = yaml.safe_load((DATA / f"{name}.yaml").read_text())
    tree = _mutate(good, data)
    path = tmp_path_factory.mktemp("w") / "world.yaml"
    if data.draw(st.booleans()):
        path.write_text(yaml.safe_dump(tree))
    else:
        path.write_bytes(_bytes_mutations(data, (DATA / f"{name}.yaml").read_bytes()))
    world = _expect_ours(load_map, str(path))
    if world is not None:
        _expect_ours(_use_world, world)


@given(data=st.data())
def test_ros_map_and_pgm_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.world.maps import load_ros_map

    CASES["ROS map YAML + PGM"] += 1
    folder = tmp_path_factory.mktemp("rosmap")
    h, w = data.draw(st.integers(1, 12)), data.draw(st.integers(1, 12))
    pixels = data.draw(st.binary(min_size=h * w, max_size=h * w))
    pgm = f"P5\n{w} {h}\n255\n".encode() + pixels
    meta: dict[str, Any] = {
        "image": "m.pgm",
        "resolution": 0.05,
        "origin": [-1.0, -1.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    if data.draw(st.booleans()):
        meta = _mutate(meta, data)
    else:
        pgm = _bytes_mutations(data, pgm)
    (folder / "m.pgm").write_bytes(pgm)
    (folder / "m.yaml").write_text(yaml.safe_dump(meta) if isinstance(meta, dict) else str(meta))
    grid = _expect_ours(load_ros_map, folder / "m.yaml")
    if grid is not None:
        assert np.isfinite(grid.resolution) and grid.resolution > 0
        assert all(math.isfinite(v) for v in grid.extent())
