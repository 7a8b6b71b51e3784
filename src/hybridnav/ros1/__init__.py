"""ROS 1 integration: the navigator as a rospy node, the simulator as a ROS robot, session recording.

Only this subpackage imports rospy. ROS 1's Python modules come from the distribution's packages (Debian:
``apt-get install ros-core python3-rospy python3-sensor-msgs python3-nav-msgs python3-geometry-msgs
python3-tf2-msgs python3-rosbag``) and live in the system interpreter's site directory, outside any virtual
environment: :func:`import_rospy` finds them through the interpreter that runs ``roscore``.
"""

from __future__ import annotations

import functools
import shutil
import subprocess
import sys
from typing import Any

from hybridnav.errors import HybridnavError


class RosUnavailableError(HybridnavError, RuntimeError):
    """ROS 1 (rospy and its message packages) is not installed."""


INSTALL_HINT = (
    "ROS 1 is not installed: on Debian / Ubuntu run `sudo apt-get install ros-core python3-rospy "
    "python3-sensor-msgs python3-nav-msgs python3-geometry-msgs python3-tf2-msgs python3-rosbag`"
)


@functools.lru_cache(maxsize=1)
def _system_site_dirs() -> tuple[str, ...]:
    """The site directories of the interpreter that runs ``roscore`` (where the ROS Python packages are)."""
    exe = shutil.which("roscore") or shutil.which("rosmaster")
    if exe is None:
        return ()
    try:
        with open(exe, "rb") as f:
            first = f.readline().decode(errors="replace").strip()
    except OSError:
        return ()
    if not first.startswith("#!"):
        return ()
    interp = first[2:].split()
    if interp and interp[0].endswith("/env"):
        interp = interp[1:]
    if not interp:
        return ()
    code = "import rospy, os; print(os.path.dirname(os.path.dirname(rospy.__file__)))"
    try:
        out = subprocess.run([*interp, "-c", code], capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return ()
    return tuple(line for line in out.stdout.splitlines() if line)


def import_rospy() -> Any:
    """``rospy``, from this environment or else from the system's ROS installation (appended to ``sys.path``,
    so that this environment's own packages keep precedence); :class:`RosUnavailableError` if neither has it."""
    try:
        import rospy

        return rospy
    except ImportError:
        pass
    for d in _system_site_dirs():
        if d not in sys.path:
            sys.path.append(d)
    try:
        import rospy
    except ImportError as e:
        raise RosUnavailableError(f"{INSTALL_HINT} ({e})") from e
    return rospy


def ros_available() -> bool:
    try:
        import_rospy()
    except RosUnavailableError:
        return False
    return True


def require_master() -> None:
    """Raise :class:`RosUnavailableError` at once when no ROS master answers at ``ROS_MASTER_URI`` (rospy would
    wait, then fail with a ``ROSInitException`` traceback)."""
    import_rospy()
    import os
    import socket

    import rosgraph

    uri = rosgraph.get_master_uri()
    old = socket.getdefaulttimeout()
    socket.setdefaulttimeout(3.0)
    try:
        online = rosgraph.is_master_online()
    finally:
        socket.setdefaulttimeout(old)
    if not online:
        where = "ROS_MASTER_URI" if os.environ.get("ROS_MASTER_URI") else "the default ROS_MASTER_URI"
        raise RosUnavailableError(
            f"no ROS master answers at {uri} ({where}): start one with `roscore`, or set ROS_MASTER_URI to the "
            "robot's (e.g. http://ROBOT:11311)"
        )
