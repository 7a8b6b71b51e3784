"""Robot profile YAML files, fuzzed. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CASES, DATA, _bytes_mutations, _expect_ours, _mutate, _use_profile


@pytest.mark.parametrize("name", ["limo", "turtlebot3_burger"])
@given(data=st.data())
def test_robot_profile_fuzz(name: str, data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.robot import load_profile

    CASES["robot profile YAML"] += 1
    src = DATA.parents[1] / "profiles" / f"{name}.yaml"
    tree = _mutate(yaml.safe_load(src.read_text()), data)
    path = tmp_path_factory.mktemp("p") / "bot.yaml"
    if data.draw(st.booleans()):
        path.write_text(yaml.safe_dump(tree))
    else:
        path.write_bytes(_bytes_mutations(data, src.read_bytes()))
    profile = _expect_ours(load_profile, str(path))
    if profile is not None:
        _expect_ours(_use_profile, profile)
