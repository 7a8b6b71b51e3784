from __future__ import annotations

import os
import random
import time
from collections.abc import Iterator

import pytest


@pytest.fixture
def domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """A DDS domain of this test's own (so that parallel runs and other tests do not see each other)."""
    d = str(random.Random(os.getpid() + time.monotonic_ns()).randint(100, 200))
    monkeypatch.setenv("ROS_DOMAIN_ID", d)
    yield {**os.environ, "ROS_DOMAIN_ID": d}
