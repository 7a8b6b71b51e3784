"""A ``hybridnav`` command in a process of its own (the soak's, the load bench's and the replay's nodes)."""

from __future__ import annotations

import pathlib
import signal
import subprocess
import sys
import time

from hybridnav.errors import HybridnavError


class SoakError(HybridnavError):
    """A process of the soak did not come up (its log says why)."""


class Managed:
    """A ``hybridnav`` command in a process of its own, its output to ``log``."""

    def __init__(self, name: str, args: list[str], log_path: pathlib.Path) -> None:
        self.name, self.args, self.log_path = name, args, log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self.started = 0.0

    def start(self) -> None:
        from hybridnav.procs import spawn

        with open(self.log_path, "ab") as f:  # the process keeps its own copy of the descriptor
            self.proc = spawn([sys.executable, "-m", "hybridnav.cli", *self.args], stdout=f, stderr=subprocess.STDOUT)
        self.starts += 1
        self.started = time.monotonic()

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def dead(self) -> bool:
        return self.proc is not None and self.proc.poll() is not None

    def kill(self) -> None:
        """SIGKILL to the process and whatever it started (a fault the soak injects)."""
        from hybridnav.procs import stop_group

        if self.proc is not None:
            stop_group(self.proc, signal.SIGKILL)

    def stop(self) -> None:
        """SIGINT (a node's clean exit: zero commands, the SLAM map written), SIGKILL to its group after 20 s."""
        from hybridnav.procs import stop_group

        if self.proc is not None:
            stop_group(self.proc, signal.SIGINT, 20.0)
