"""Whether a command that starts processes leaves any behind: start it, wait until its children are up, signal it,
and look for every process it had started (by pid and start time, so a reused pid is not mistaken for one)."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time
from dataclasses import dataclass


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, start time in clock ticks) of a live process, or None."""
    try:
        text = pathlib.Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    if fields[0] == "Z":  # a zombie has ended
        return None
    return int(fields[1]), int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """Every live process below ``root``: pid -> start time."""
    parents: dict[int, list[int]] = {}
    starts: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (st := _stat(int(entry))) is not None:
            parents.setdefault(st[0], []).append(int(entry))
            starts[int(entry)] = st[1]
    out: dict[int, int] = {}
    todo = [root]
    while todo:
        for child in parents.get(todo.pop(), []):
            if child in starts and child not in out:
                out[child] = starts[child]
                todo.append(child)
    return out


def _alive(pid: int, start: int) -> bool:
    st = _stat(pid)
    return st is not None and st[1] == start


@dataclass
class Outcome:
    returncode: int
    stderr: str
    #: how many processes it had started (all of them seen alive at once)
    started: int
    #: those still alive afterwards (killed by the check)
    survivors: list[int]
    #: the survivors' command lines
    survivor_commands: list[str]


def signal_mid_run(
    args: list[str],
    env: dict[str, str],
    log: pathlib.Path,
    *,
    children: int,
    sig: int = signal.SIGTERM,
    after_s: float = 3.0,
    up_timeout_s: float = 240.0,
    exit_timeout_s: float = 90.0,
    settle_s: float = 0.0,
) -> Outcome:
    """``hybridnav ARGS``: once at least ``children`` processes below it are alive, wait ``after_s`` more, send it
    ``sig``, wait for it to exit (SIGKILL: it cannot; then ``settle_s`` for its children to follow) and report
    which of the processes it had started outlived it."""
    with open(log, "wb") as f:
        proc = subprocess.Popen([sys.executable, "-m", "hybridnav.cli", *args], env=env, stdout=f, stderr=f)
    seen: dict[int, int] = {}
    try:
        deadline = time.monotonic() + up_timeout_s
        while len(descendants(proc.pid)) < children:
            assert proc.poll() is None, f"it exited with {proc.returncode} first: {log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, f"fewer than {children} children after {up_timeout_s} s"
            time.sleep(0.2)
        end = time.monotonic() + after_s
        while time.monotonic() < end:
            seen.update(descendants(proc.pid))
            time.sleep(0.2)
        seen.update(descendants(proc.pid))
        proc.send_signal(sig)
        rc = proc.wait(exit_timeout_s)
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline and any(_alive(p, s) for p, s in seen.items()):
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    survivors = [p for p, s in seen.items() if _alive(p, s)]
    commands = []
    for p in survivors:
        try:
            commands.append(pathlib.Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode())
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
    return Outcome(rc, log.read_text(errors="replace"), len(seen), survivors, commands)


def assert_no_orphans(o: Outcome, sig: int = signal.SIGTERM) -> None:
    """Every process the command started ended with it; it said it was stopped, with no traceback."""
    assert not o.survivors, f"{len(o.survivors)} of {o.started} outlived the command: {o.survivor_commands}"
    if sig == signal.SIGTERM:
        assert o.returncode == 143 and "terminated (SIGTERM)" in o.stderr, (o.returncode, o.stderr[-3000:])
    elif sig == signal.SIGINT:
        assert o.returncode == 130 and "interrupted" in o.stderr, (o.returncode, o.stderr[-3000:])
    assert "Traceback" not in o.stderr, o.stderr[-3000:]
