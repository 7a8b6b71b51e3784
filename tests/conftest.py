from __future__ import annotations

import atexit
import os
import pathlib
import shutil
import sys
import tempfile
from collections.abc import Iterator
from typing import Any

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))  # the tests' shared helpers (fuzzing.py)

#: the suite's own temporary folder: every test, and every process a test starts (they inherit TMPDIR), writes its
#: temporary files (pytest's tmp_path, SB3's and genpy's folders, IDL sources, Ray's session) here, and the folder is
#: removed when the run passes, so a run leaves nothing behind in the system's temporary folder
SUITE_TMP = tempfile.mkdtemp(prefix="hybridnav-tests-")
os.environ["TMPDIR"] = SUITE_TMP
tempfile.tempdir = None  # gettempdir() reads TMPDIR again


_PASSED = False


def _remove_suite_tmp() -> None:
    # at exit, registered before any test ran, so after the exit handlers that tests' libraries register (genpy's
    # removes its message folders in here): the folder goes last, and only when the run passed
    if _PASSED:
        shutil.rmtree(SUITE_TMP, ignore_errors=True)


atexit.register(_remove_suite_tmp)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    global _PASSED
    _PASSED = exitstatus == 0
    if not _PASSED:
        sys.stderr.write(f"\nthe failed run's temporary files are kept in {SUITE_TMP}\n")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The property tests are marked ``fuzz`` (``make test-slow`` runs them again under the longer profile)."""
    for item in items:
        if item.path.name.startswith("test_fuzz_"):
            item.add_marker(pytest.mark.fuzz)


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
