"""Demonstrations, training and sweep configs, fuzzed. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CASES, _bytes_mutations, _expect_ours, _mutate


@given(data=st.data())
def test_demonstrations_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.learning.demos import Demonstrations

    CASES["demonstrations"] += 1
    n = data.draw(st.integers(1, 20))
    demos = Demonstrations(
        obs=np.zeros((n, 25), np.float32), act=np.zeros((n, 2), np.float32), episode=np.zeros(n, np.int64), meta={}
    )
    path = tmp_path_factory.mktemp("demo") / "d.npz"
    demos.save(path)
    if data.draw(st.booleans()):
        path.write_bytes(_bytes_mutations(data, path.read_bytes()))
    else:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        key = data.draw(st.sampled_from(sorted(arrays)))
        arrays[key] = data.draw(st.sampled_from([np.full((n, 3), np.nan), np.zeros(0), np.array("x"), arrays[key][:1]]))
        np.savez(path, **arrays)
    got = _expect_ours(Demonstrations.load, path)
    if got is not None:
        assert len(got.obs) == len(got.act) == len(got.episode)
        assert np.all(np.isfinite(got.obs)) and np.all(np.isfinite(got.act))


@given(data=st.data())
def test_train_config_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.config import load_config, to_dict
    from hybridnav.learning.config import TrainConfig

    CASES["train config"] += 1
    good = to_dict(TrainConfig())
    tree = _mutate(good, data)
    path = tmp_path_factory.mktemp("cfg") / "c.yaml"
    path.write_text(yaml.safe_dump(tree) if data.draw(st.booleans()) else data.draw(st.text(max_size=200)))
    _expect_ours(load_config, TrainConfig, str(path), {}, "training config")


@given(data=st.data())
def test_sweep_config_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.learning.sweep import load_sweep

    CASES["sweep config"] += 1
    good = {
        "base": {"map": "map1", "method": "sac", "steps": 2000},
        "space": {"learning_rate": {"loguniform": [1e-4, 1e-3]}, "batch_size": {"choice": [64, 128]}},
        "trials": 3,
        "minutes": 5.0,
    }
    tree = _mutate(good, data)
    path = tmp_path_factory.mktemp("sweep") / "s.yaml"
    path.write_text(yaml.safe_dump(tree) if data.draw(st.booleans()) else data.draw(st.text(max_size=200)))
    got = _expect_ours(load_sweep, path)
    if got is not None:
        assert got.trials >= 1 and got.minutes > 0 and got.space
