from __future__ import annotations

import pathlib
import sys
from typing import Any

import pytest

#: test data shipped with the repository (maps, Moving AI benchmarks, peer worlds): see tests/data/README.md
DATA = pathlib.Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def test_data() -> pathlib.Path:
    assert (DATA / "maps").is_dir(), f"the test data is missing: {DATA} (it is part of the repository)"
    return DATA


def pytest_terminal_summary(terminalreporter: Any) -> None:
    """How many cases the property (fuzz) tests generated, per loader (README's reliability figures)."""
    mod = sys.modules.get("test_fuzz") or sys.modules.get("tests.test_fuzz")
    cases = getattr(mod, "CASES", None)
    if cases:
        parts = ", ".join(f"{k} {v}" for k, v in sorted(cases.items()))
        terminalreporter.write_line(f"fuzz cases: {sum(cases.values())} ({parts})")
