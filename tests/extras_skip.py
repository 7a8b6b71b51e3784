"""Tests of an optional extra skip, naming the extra, where it is not installed; with ``HYBRIDNAV_REQUIRE_EXTRAS=1``
(CI, whose environment has every extra) they fail instead, so that a broken install is not hidden by skips."""

from __future__ import annotations

import os

import pytest

from hybridnav.extras import Need, missing_message, missing_modules


def missing_reason(extra: str, *modules: str) -> str | None:
    """Why a test of ``extra`` (its ``modules``; none: all of them) cannot run here, or None."""
    absent = missing_modules(Need(extra, modules))
    return missing_message("this test", extra, absent) if absent else None


def _required() -> bool:
    return os.environ.get("HYBRIDNAV_REQUIRE_EXTRAS") == "1"


def require_extra(extra: str, *modules: str) -> None:
    """At a test module's top: skip the module without ``extra`` (fail when extras are required)."""
    reason = missing_reason(extra, *modules)
    if reason is None:
        return
    if _required():
        raise RuntimeError(reason + " (HYBRIDNAV_REQUIRE_EXTRAS=1)")
    pytest.skip(reason, allow_module_level=True)


def needs_extra(extra: str, *modules: str) -> pytest.MarkDecorator:
    """A mark: skip the test without ``extra`` (run it, and let it fail, when extras are required)."""
    reason = missing_reason(extra, *modules)
    return pytest.mark.skipif(reason is not None and not _required(), reason=reason or "")
