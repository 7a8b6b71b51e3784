"""`hybridnav ros2 record` stops on SIGTERM (a launch system's stop) and on SIGINT even when started with SIGINT
ignored (a background job's inheritance), with its bag written either way."""

from __future__ import annotations

import pathlib
import signal
import subprocess
import sys
import time

import pytest

from extras_skip import require_extra

require_extra("ros2", "cyclonedds")
require_extra("ros2", "rosbags")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT-after-SIG_IGN"])
def test_a_recorder_stopped_by_a_signal_writes_its_bag(
    sig: signal.Signals, domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    bag = tmp_path / "bag"

    def ignore_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    p = subprocess.Popen([sys.executable, "-m", "hybridnav.cli", "ros2", "record", "--out", str(bag)], env=domain,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, preexec_fn=ignore_sigint)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list(tmp_path.glob(".bag.*")):
            time.sleep(0.1)  # the staging folder: the recorder is up
        time.sleep(0.5)
        p.send_signal(sig)
        out, _ = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, out[-2000:]
    assert (bag / "metadata.yaml").is_file() and not list(tmp_path.glob(".bag.*"))
