"""The env's reset and step, and its config, fuzzed. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CASES, _expect_ours, _mutate
from hybridnav.errors import HybridnavError

_ENVS: dict[str, Any] = {}


@given(
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(
        st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)),
        min_size=1,
        max_size=12,
    ),
    name=st.sampled_from(["map1", "map2", "map3"]),
)
def test_env_reset_and_step_fuzz(seed: int, actions: list[tuple[float, float]], name: str) -> None:
    """Any seed, any action (NaN and inf included): a finite observation in the space, or the project's error."""
    CASES["env reset/step"] += 1
    env = _env(name)
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions:
        try:
            obs, r, term, trunc, _ = env.step(np.array(a))
        except HybridnavError:
            assert not np.all(np.isfinite(a)), "a finite action was refused"
            continue
        assert np.all(np.isfinite(a)), "a non-finite action was accepted"
        assert env.observation_space.contains(obs) and math.isfinite(r)
        if term or trunc:
            obs, _ = env.reset(seed=seed + 1)


def _env(name: str) -> Any:
    from hybridnav.envs.nav import NavEnv

    if name not in _ENVS:
        _ENVS[name] = NavEnv(map=name)
    return _ENVS[name]


@given(data=st.data())
def test_env_config_fuzz(data: st.DataObject) -> None:
    """Random values for any EnvConfig field: the env refuses them (our error) or runs."""
    from hybridnav.config import to_dict
    from hybridnav.envs.nav import NavEnv
    from hybridnav.sim.config import EnvConfig

    CASES["env config"] += 1
    tree = _mutate({**to_dict(EnvConfig()), "map": "map1"}, data)
    env = _expect_ours(NavEnv, tree)
    if env is not None:
        _expect_ours(lambda: (env.reset(seed=0), env.step(np.zeros(2))))
