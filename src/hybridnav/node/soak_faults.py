"""Faults a soak injects mid-goal (``hybridnav soak --faults ...``), each measured from the outside.

- ``kill-sim``: the simulator gets SIGKILL. The navigator must stop the robot: every ``/cmd_vel`` later than its
  ``timeout_s`` + one control period after the last scan is zero. The simulator is started again after 3 s (a new
  episode: the robot where it starts, the true pose on ``/initialpose``, its clock from 0 again); the navigator
  keeps running and the next goal is served.
- ``kill-nav``: the navigator gets SIGKILL. The simulator's own command timeout must stop the robot: the command
  it applies is zero within ``cmd_timeout_s`` + one step (wall clock at its speed) of the last command it got. The
  goal under way ends "aborted" (its server is gone); the navigator is started again with the true pose and takes
  the next goal.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from hybridnav.node.soak import ENDED, FAULTED, GoalRecord, SoakLog


class Mission(Protocol):
    """What a fault needs of the soak's mission (:class:`hybridnav.node.mission.Mission`)."""

    procs: dict[str, Any]
    log: SoakLog
    lock: threading.Lock
    spec: Any
    #: (monotonic time, v, w) of the commands seen on /cmd_vel and of those the simulator applied
    cmd_log: deque[tuple[float, float, float]]
    applied_log: deque[tuple[float, float, float]]
    #: the arrival times (monotonic) of the newest scans
    scan_log: deque[float]

    def now(self) -> float: ...

    def restart(self, name: str) -> None: ...


#: the navigator's watchdog and control period (its defaults: ``timeout_s`` 0.5 s, 10 Hz)
NAV_TIMEOUT_S, NAV_PERIOD_S = 0.5, 0.1
#: the simulator's command timeout (s of sim time) and its step (s)
SIM_CMD_TIMEOUT_S, SIM_STEP_S = 0.5, 0.1
#: what the observer adds: both ends of a measured interval are messages it receives (the last command or scan,
#: the first zero), each delivered a few ms late, by how much differs (20 ms: the jitter seen on a loaded machine)
OBSERVED_S = 0.02


def stopped_after(
    log: Sequence[tuple[float, float, float]], t0: float, ref: float | None = None
) -> tuple[float | None, int]:
    """From commands (monotonic time, v, w) seen after ``t0`` (the fault): how long after ``ref`` (the last input
    before the fault, from which the timeout runs; default ``t0``) the robot was commanded zero for good (the first
    zero after the last non-zero; None when the last one was not zero), and how many commands came."""
    ref = t0 if ref is None else ref
    cmds = [(t - ref, v, w) for t, v, w in log if t >= t0]
    last_moving = max((t for t, v, w in cmds if v != 0.0 or w != 0.0), default=None)
    stop = next((t for t, v, w in cmds if v == 0.0 and w == 0.0 and (last_moving is None or t > last_moving)), None)
    return stop, len(cmds)


def last_before(times: Sequence[float], t0: float) -> float | None:
    """The latest of ``times`` (monotonic) before ``t0``."""
    return max((t for t in times if t <= t0), default=None)


def kill_sim(m: Mission, active: GoalRecord) -> dict[str, Any]:
    t0 = time.monotonic()
    m.procs["sim"].kill()
    m.log.event(m.now(), "fault", "kill-sim: SIGKILL to the simulator")
    time.sleep(3.0)
    with m.lock:  # the watchdog's timeout runs from the last scan the navigator got
        stop, n = stopped_after(list(m.cmd_log), t0, last_before(list(m.scan_log), t0))
    deadline = NAV_TIMEOUT_S + NAV_PERIOD_S + OBSERVED_S
    alive = not m.procs["navigator"].dead()
    m.restart("sim")
    return {
        "fault": "kill-sim", "t": round(m.now(), 2), "goal": active.index, "stopped_after_s": stop,
        "deadline_s": deadline, "commands_after": n, "navigator_alive": alive,
        "ok": stop is not None and stop <= deadline and alive,
    }  # fmt: skip


def kill_nav(m: Mission, active: GoalRecord) -> dict[str, Any]:
    t0 = time.monotonic()
    m.procs["navigator"].kill()
    m.log.event(m.now(), "fault", "kill-nav: SIGKILL to the navigator")
    deadline = (SIM_CMD_TIMEOUT_S + SIM_STEP_S) / m.spec.speed + OBSERVED_S
    time.sleep(deadline + 1.5)
    with m.lock:  # the simulator's timeout runs from the last command it got
        stop, n = stopped_after(list(m.applied_log), t0, last_before([t for t, _, _ in m.cmd_log], t0))
        if not active.status:
            active.status, active.reason, active.t_end = "aborted", FAULTED, m.now()
    m.restart("navigator")
    return {
        "fault": "kill-nav", "t": round(m.now(), 2), "goal": active.index, "stopped_after_s": stop,
        "deadline_s": deadline, "statuses_after": n, "ok": stop is not None and stop <= deadline,
    }  # fmt: skip


FAULTS: dict[str, Callable[[Mission, GoalRecord], dict[str, Any]]] = {"kill-sim": kill_sim, "kill-nav": kill_nav}


def next_goals(faults: list[dict[str, Any]], goals: list[GoalRecord]) -> None:
    """Each fault's ``next_goal``: the outcome of the first goal sent after it that was driven to its end (None
    when the soak ended before one was)."""
    for f in faults:
        after = [
            g for g in goals if g.index > f["goal"] and g.plan == "go" and g.status and g.reason not in (FAULTED, ENDED)
        ]
        f["next_goal"] = after[0].status if after else None
