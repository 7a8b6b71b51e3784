"""Child processes that never outlive the command that started them (the soak's nodes, a roscore of our own, the
load bench's and the replay's nodes).

:func:`spawn` starts a child in a process group (a session) of its own, so that a terminal's Ctrl-C reaches the
command alone, which then stops its children in order (a SLAM node writes its map on SIGINT). Every way out of the
command stops them:

- a clean exit, an exception, Ctrl-C: the command's own ``finally`` blocks, and :func:`stop_all` at exit for any
  child still running (its whole group: a roscore's master and rosout too);
- SIGTERM: the command line (:func:`terminate_as_interrupt`) turns it into :class:`Terminated`, a
  ``KeyboardInterrupt``, so the same ``finally`` blocks run and the records so far are written;
- SIGKILL, or a crash of the interpreter: the kernel sends each child SIGTERM when its parent dies
  (``PR_SET_PDEATHSIG``, Linux), which the launcher (``python -m hybridnav.procs PID COMMAND...``) asks for before
  it executes the child's command.

Spawn from a thread that lives as long as the child (the main thread): the kernel's signal follows the thread that
started the child, not the process.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from typing import IO, Any

_children: list[subprocess.Popen[bytes]] = []
_lock = threading.Lock()
_registered = False
_main_pid: int | None = None


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as a ``KeyboardInterrupt`` so that cleanup runs as for Ctrl-C."""


def spawn(
    argv: Sequence[str],
    *,
    stdout: IO[Any] | int | None = None,
    stderr: IO[Any] | int | None = None,
    env: dict[str, str] | None = None,
) -> subprocess.Popen[bytes]:
    """Start ``argv`` in a process group of its own that dies with this process (see the module docstring)."""
    global _registered
    cmd = [sys.executable, "-m", "hybridnav.procs", str(os.getpid()), *argv]
    proc = subprocess.Popen(cmd, stdout=stdout, stderr=stderr, env=env, start_new_session=True)
    with _lock:
        _children[:] = [p for p in _children if p.poll() is None]
        _children.append(proc)
        if not _registered:
            atexit.register(stop_all)
            _registered = True
    return proc


def signal_group(proc: subprocess.Popen[bytes], sig: int) -> None:
    """Send ``sig`` to the child's process group (it and whatever it started), if any of it is still there."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)


def stop_group(proc: subprocess.Popen[bytes], sig: int = signal.SIGTERM, timeout_s: float = 10.0) -> None:
    """``sig`` to the child's group, SIGKILL to the group after ``timeout_s`` if the child has not exited; then
    SIGKILL to what is left of the group (a grandchild that ignored the signal)."""
    if proc.poll() is None:
        signal_group(proc, sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            signal_group(proc, signal.SIGKILL)
            proc.wait(10)
    deadline = time.monotonic() + 2.0
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    signal_group(proc, signal.SIGKILL)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


def stop_all() -> None:
    """Stop every child :func:`spawn` started that is still running (SIGTERM, SIGKILL after 10 s), with its group."""
    with _lock:
        live = list(_children)
        _children.clear()
    for p in live:
        stop_group(p)


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """For the ``with`` block: in this (main) process, SIGTERM raises :class:`Terminated` in the main thread; in a
    process forked from it (a worker pool), SIGTERM keeps its default action. The handler before is restored."""
    global _main_pid
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _main_pid = os.getpid()
    before = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


def _on_sigterm(signum: int, frame: object) -> None:
    if os.getpid() != _main_pid:  # a forked worker inherited the handler: die as SIGTERM would have it die
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)
        return
    raise Terminated()


class SignalSafeEvent(threading.Event):
    """A :class:`threading.Event` that a signal handler may set: :meth:`set` takes no lock (an Event's ``set`` takes
    its condition's lock, which the main thread may hold, inside its own ``wait`` or ``set``, when the handler runs
    there: the handler then waits on it forever, as a second SIGTERM during the first one's ``set`` did). The flag
    is a plain attribute and the waiters are woken through a pipe that stays readable once set."""

    def __init__(self) -> None:
        super().__init__()
        self._safe_flag = False
        self._rfd, self._wfd = os.pipe()
        os.set_blocking(self._wfd, False)

    def set(self) -> None:
        self._safe_flag = True
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._wfd, b"x")

    def is_set(self) -> bool:
        return self._safe_flag

    def clear(self) -> None:
        raise NotImplementedError("a SignalSafeEvent is set once")

    def wait(self, timeout: float | None = None) -> bool:
        import select

        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._safe_flag:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                break
            with contextlib.suppress(InterruptedError):
                select.select([self._rfd], [], [], left)
        return self._safe_flag

    def __del__(self) -> None:
        for fd in (self._rfd, self._wfd):
            with contextlib.suppress(OSError):
                os.close(fd)


def stop_on_signals(stop: threading.Event | None = None) -> threading.Event:
    """``stop`` (a new event if None), set by SIGINT and SIGTERM when called from the main thread (a node run in a
    test's thread is stopped through the event alone). The handler sets a :class:`SignalSafeEvent` (no lock taken
    in the handler); an ordinary ``stop`` handed in follows it through a thread of its own."""
    if threading.current_thread() is not threading.main_thread():
        return stop or threading.Event()
    safe = stop if isinstance(stop, SignalSafeEvent) else SignalSafeEvent()
    if stop is not None and stop is not safe:
        theirs = stop

        def follow() -> None:
            safe.wait()
            theirs.set()

        threading.Thread(target=follow, name="stop on signals", daemon=True).start()

    def shutdown(signum: int, frame: Any) -> None:
        if not safe.is_set():  # the next signals of a burst: nothing more to do (and no frames to pile up)
            safe.set()

    signal.signal(signal.SIGINT, shutdown)
    signal.signal(signal.SIGTERM, shutdown)
    return stop if stop is not None else safe


def _launch(argv: list[str]) -> None:
    """``python -m hybridnav.procs PARENT_PID COMMAND...``: ask for SIGTERM when the parent dies, then become
    COMMAND (the request holds across exec)."""
    parent, command = int(argv[0]), argv[1:]
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the request: nobody to outlive
        sys.exit(1)
    os.execvp(command[0], command)


if __name__ == "__main__":
    _launch(sys.argv[1:])
