from __future__ import annotations

import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared_data() -> pathlib.Path:
    data = SHARED / "data"
    assert data.is_dir(), f"the tests read the benchmark data in {data} (../shared/data beside the repo)"
    return data
