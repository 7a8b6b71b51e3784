"""The fuzz tests' shared parts. Property: no input reaches a Python traceback. Every loader, fed mutated valid files,
random bytes and random field values, returns a valid object or raises the project's own error
(:class:`HybridnavError`); so do the env's ``reset`` and ``step``. The number of generated cases is reported at the
end of the run (``conftest.py``).

``make test`` runs the ``default`` Hypothesis profile; ``make test-all`` sets ``HYPOTHESIS_PROFILE=all`` (10x).

This module holds what the ``test_fuzz_*`` files of each package share: the profiles, the case counter, the
mutations, the check that an error is the project's own."""

from __future__ import annotations

import copy
import os
import pathlib
from collections import Counter
from typing import Any

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from hybridnav.errors import HybridnavError

settings.register_profile(
    "default", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile("all", max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

DATA = pathlib.Path(__file__).resolve().parents[1] / "src" / "hybridnav" / "world" / "data"

#: generated cases per property (reported by conftest.py's terminal summary)
CASES: Counter[str] = Counter()

#: any value a YAML or JSON file can hold, non-finite numbers included
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=10,
)


def _paths(tree: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path (keys / indices) into a nested structure of dicts and lists."""
    out = [prefix]
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _paths(v, (*prefix, i))
    return out


def _mutate(tree: Any, data: st.DataObject) -> Any:
    """``tree`` with one node replaced by a random value, deleted, or given an unknown key."""
    tree = copy.deepcopy(tree)
    paths = [p for p in _paths(tree) if p]
    path = data.draw(st.sampled_from(paths))
    parent = tree
    for k in path[:-1]:
        parent = parent[k]
    how = data.draw(st.sampled_from(["replace", "replace", "replace", "delete", "extra"]))
    if how == "replace":
        parent[path[-1]] = data.draw(values)
    elif how == "delete":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[data.draw(st.text(min_size=1, max_size=8))] = data.draw(values)
    return tree


def _expect_ours(fn: Any, *args: Any) -> Any:
    """Call ``fn``; any exception must be the project's own (with a one-line-able message)."""
    try:
        return fn(*args)
    except HybridnavError as e:
        assert str(e).strip(), f"{type(e).__name__} without a message"
        return None


def _bytes_mutations(data: st.DataObject, raw: bytes) -> bytes:
    kind = data.draw(st.sampled_from(["truncate", "flip", "random", "empty", "splice"]))
    if kind == "truncate":
        return raw[: data.draw(st.integers(0, max(len(raw) - 1, 0)))]
    if kind == "flip":
        b = bytearray(raw)
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(b) - 1))
            b[i] = data.draw(st.integers(0, 255))
        return bytes(b)
    if kind == "random":
        return data.draw(st.binary(max_size=2048))
    if kind == "empty":
        return b""
    i = data.draw(st.integers(0, len(raw)))
    return raw[:i] + data.draw(st.binary(max_size=64)) + raw[i:]


def _use_world(world: Any) -> None:
    """A world that loaded must work: an env on it resets and steps (or says it cannot place the robot)."""
    from hybridnav.envs.nav import NavEnv

    env = NavEnv({"task": {"max_steps": 5}}, world=world)
    env.reset(seed=0)
    env.step(np.zeros(2))


def _use_profile(profile: Any) -> None:
    """A robot profile that loaded must work: an env of that robot resets and steps (or says it cannot place it)."""
    from hybridnav.config import merge
    from hybridnav.envs.config import map_env_config, with_max_steps
    from hybridnav.envs.nav import NavEnv

    env = NavEnv(config=with_max_steps(merge(map_env_config("map1"), profile), 5))
    env.reset(seed=0)
    env.step(np.zeros(2))


SLAM_DATA = pathlib.Path(__file__).resolve().parent / "data" / "slam"
