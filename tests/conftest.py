from __future__ import annotations

import pathlib

import pytest

#: test data shipped with the repository (maps, Moving AI benchmarks, peer worlds): see tests/data/README.md
DATA = pathlib.Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def test_data() -> pathlib.Path:
    assert (DATA / "maps").is_dir(), f"the test data is missing: {DATA} (it is part of the repository)"
    return DATA
