from __future__ import annotations

import pathlib
import sys
from collections.abc import Iterator
from typing import Any

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))  # the tests' shared helpers (fuzzing.py)

#: test data shipped with the repository (maps, Moving AI benchmarks, peer worlds): see tests/data/README.md
DATA = pathlib.Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def test_data() -> pathlib.Path:
    assert (DATA / "maps").is_dir(), f"the test data is missing: {DATA} (it is part of the repository)"
    return DATA


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[None]:
    """One local Ray instance (2 CPUs, no dashboard) for the test module that asks for it."""
    from hybridnav.distributed import import_ray, ray_init

    started = ray_init(None, 2)
    yield
    if started:
        import_ray().shutdown()


def pytest_terminal_summary(terminalreporter: Any) -> None:
    """How many cases the property (fuzz) tests generated, per loader (README's reliability figures)."""
    mod = sys.modules.get("fuzzing")
    cases = getattr(mod, "CASES", None)
    if cases:
        parts = ", ".join(f"{k} {v}" for k, v in sorted(cases.items()))
        terminalreporter.write_line(f"fuzz cases: {sum(cases.values())} ({parts})")
