from __future__ import annotations

from collections.abc import Iterator

import pytest
from ros1_helpers import roscore  # noqa: F401 - the fixture, for every ROS 1 test module


@pytest.fixture(autouse=True)
def _forget_private_params(request: pytest.FixtureRequest) -> Iterator[None]:
    """The session's roscore keeps the private parameters a node was started with (``_name:=value`` goes to the
    parameter server): after a test that used the master, the next node of the same name would read them. They
    are deleted after each such test."""
    yield
    if "roscore" not in request.fixturenames:
        return
    import rosgraph

    master = rosgraph.Master("/hybridnav_test_cleanup")
    for ns in ("/hybridnav_sim", "/hybridnav_navigator", "/hybridnav_slam", "/use_sim_time"):
        try:
            if master.hasParam(ns):
                master.deleteParam(ns)
        except Exception:  # the master is gone: nothing to forget
            pass
