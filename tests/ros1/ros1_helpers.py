"""Helpers of the ROS 1 tests: one roscore for the session (the ``roscore`` fixture, in conftest.py), the processes
under test, the test's own rospy node."""

from __future__ import annotations

import os
import pathlib
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import pytest

from hybridnav.ros1 import ros_available

needs_ros = pytest.mark.skipif(
    not ros_available() and os.environ.get("HYBRIDNAV_REQUIRE_ROS") != "1",
    reason="ROS 1 is not installed (HYBRIDNAV_REQUIRE_ROS=1 makes this a failure)",
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return int(s.getsockname()[1])


# one roscore for every ROS 1 test module: the tests' own rospy node (``_probe``) can be initialized once per process
# and stays registered with the master it met first
@pytest.fixture(scope="session")
def roscore(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    from hybridnav.ros1 import import_rospy

    import_rospy()  # fails (not skips) when ROS is required and missing
    home = tmp_path_factory.mktemp("ros")
    port = _free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://localhost:{port}", "ROS_HOME": str(home)}
    env["ROS_LOG_DIR"] = str(home / "log")
    proc = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    old = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_HOME", "ROS_LOG_DIR")}
    os.environ.update({k: env[k] for k in old})
    try:
        deadline = time.monotonic() + 30
        import rosgraph

        while not rosgraph.is_master_online():
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError("roscore did not start")
            time.sleep(0.2)
        yield env
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _spawn(env: dict[str, str], *args: str, log: pathlib.Path) -> subprocess.Popen[bytes]:
    f = open(log, "wb")  # noqa: SIM115 - closed with the process
    return subprocess.Popen([sys.executable, "-m", "hybridnav.cli", *args], env=env, stdout=f, stderr=subprocess.STDOUT)


def _stop(*procs: subprocess.Popen[bytes]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(2)  # SIGINT: rospy shuts down cleanly (the node sends its zero Twist)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()


_rospy: Any = None


def _probe() -> Any:
    global _rospy
    if _rospy is None:
        from hybridnav.ros1 import import_rospy

        _rospy = import_rospy()
        _rospy.init_node("hybridnav_test", anonymous=True, disable_signals=True)
    return _rospy
