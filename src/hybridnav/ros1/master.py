"""A roscore of a harness's own (``hybridnav soak --ros 1``, ``bench slam-replay --ros 1``): on a free port of
127.0.0.1, with ``ROS_MASTER_URI``, ``ROS_HOSTNAME`` and ``ROS_HOME`` set in this process's environment, so that
the processes it starts afterwards (which inherit it) and its own rospy node meet that master and no other graph."""

from __future__ import annotations

import os
import pathlib
import signal
import socket
import subprocess
import time

from hybridnav.errors import HybridnavError


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class OwnMaster:
    """``roscore -p PORT`` for the lifetime of this object (its output in ``home/../roscore.log``)."""

    def __init__(self, home: pathlib.Path, timeout_s: float = 30.0) -> None:
        import rosgraph

        home.mkdir(parents=True, exist_ok=True)
        self.port = _free_port()
        self.log_path = home.parent / "roscore.log"
        os.environ.update({"ROS_MASTER_URI": f"http://localhost:{self.port}", "ROS_HOSTNAME": "localhost",
                           "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log")})  # fmt: skip
        from hybridnav.procs import spawn

        with open(self.log_path, "ab") as f:
            self.proc = spawn(["roscore", "-p", str(self.port)], stdout=f, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout_s
        while not rosgraph.is_master_online():
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.close()
                raise HybridnavError(f"roscore did not start within {timeout_s:.0f} s (see {self.log_path})")
            time.sleep(0.2)

    def close(self) -> None:
        """SIGTERM to roscore's group (roscore, its master and rosout), SIGKILL to the group after 20 s."""
        from hybridnav.procs import stop_group

        stop_group(self.proc, signal.SIGTERM, 20.0)
