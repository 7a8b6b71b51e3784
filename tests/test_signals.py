"""A process stopped by signals stops: the stop event that SIGINT and SIGTERM set (:func:`hybridnav.procs.
stop_on_signals`) takes no lock in the handler, so a burst of signals arriving while the main thread waits on
it, or sets it, cannot leave the process waiting on itself (a simulator, killed with its soak, once did)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from hybridnav.procs import SignalSafeEvent

LOOP = """
import sys, time
from hybridnav.procs import stop_on_signals
stop = stop_on_signals(None if sys.argv[1] == "own" else __import__("threading").Event())
print("up", flush=True)
while not stop.is_set():
    stop.wait(0.0005)  # the tick loop's pacing: the handler often runs inside this wait's lock
print("stopped", flush=True)
"""


@pytest.mark.parametrize("which", ["own", "handed_in"])
def test_a_burst_of_sigterms_stops_a_node_loop(which: str) -> None:
    for _ in range(5):
        p = subprocess.Popen([sys.executable, "-c", LOOP, which], stdout=subprocess.PIPE, text=True)
        assert p.stdout is not None and p.stdout.readline().strip() == "up"
        end = time.monotonic() + 2.0
        while p.poll() is None and time.monotonic() < end:  # signals in a stream until it has ended (or hangs)
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGTERM)
        try:
            out, _ = p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            raise AssertionError("the loop waited on itself after a burst of SIGTERMs") from None
        # it stopped its loop (a SIGTERM still arriving once the interpreter is finishing ends it by default)
        assert out.strip() == "stopped" and p.returncode in (0, -signal.SIGTERM), (p.returncode, out)


def test_the_signal_safe_event_wakes_every_waiter_and_times_out_on_time() -> None:
    ev = SignalSafeEvent()
    t0 = time.monotonic()
    assert ev.wait(0.05) is False
    assert 0.045 <= time.monotonic() - t0 < 1.0
    woke: list[bool] = []
    threads = [threading.Thread(target=lambda: woke.append(ev.wait(10.0))) for _ in range(3)]
    for t in threads:
        t.start()
    time.sleep(0.05)
    ev.set()
    for t in threads:
        t.join(2.0)
    assert woke == [True, True, True] and ev.is_set() and ev.wait() is True
