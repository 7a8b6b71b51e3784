"""``hybridnav ros2 goto X Y [YAW]``: a NavigateToPose goal from the command line, as ``ros2 action send_goal
/navigate_to_pose nav2_msgs/action/NavigateToPose ... --feedback`` would send it, without ROS 2 installed."""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import TextIO

from hybridnav.ros2 import action as A
from hybridnav.ros2 import msgs as M

#: exit codes
OK, FAILED, NO_SERVER = 0, 1, 2


def _line(fb: M.NavigateToPose_Feedback) -> str:
    p = fb.current_pose.pose.position
    return (
        f"\r[goto] at ({p.x:6.2f}, {p.y:6.2f})  {fb.distance_remaining:6.2f} m to go  "
        f"{M.seconds(fb.navigation_time):6.1f} s  ETA {M.seconds(fb.estimated_time_remaining):5.1f} s  "
        f"recoveries {fb.number_of_recoveries}   "
    )


def run_goto(
    x: float,
    y: float,
    yaw: float = 0.0,
    frame: str = "map",
    action: str = "/navigate_to_pose",
    timeout_s: float = 0.0,
    server_wait_s: float = 30.0,
    stop: threading.Event | None = None,
    out: TextIO | None = None,
) -> int:
    """Send the goal (x, y, yaw: m, m, rad in ``frame``), print the feedback as one progress line, wait for the
    result. Returns 0 when it succeeded, 1 when it was rejected, aborted or canceled (Ctrl-C or ``stop`` cancels
    it; so does ``timeout_s`` > 0), 2 when no server answered within ``server_wait_s``."""
    from hybridnav.procs import stop_on_signals
    from hybridnav.ros2.transport import Ros2Node

    stream: TextIO = out if out is not None else sys.stderr
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        print(f"hybridnav ros2 goto: the goal ({x}, {y}, {yaw}) must be finite numbers", file=stream)
        return FAILED
    node = Ros2Node("hybridnav_goto")
    stop = stop_on_signals(stop)
    try:
        client = A.NavigateToPoseClient(node, action)
        client.on_feedback(lambda fb: print(_line(fb), end="", file=stream, flush=True))
        client.stop = stop
        try:
            gid, accepted = client.send_goal(x, y, yaw, frame, timeout_s=server_wait_s)
        except TimeoutError as e:
            if stop.is_set():
                return FAILED
            print(f"hybridnav ros2 goto: {e}; is `hybridnav ros2 navigate` running (same ROS_DOMAIN_ID)?",
                  file=stream)  # fmt: skip
            return NO_SERVER
        if not accepted:
            print(f"hybridnav ros2 goto: goal ({x:.2f}, {y:.2f}) rejected by {action} (see the server's log)",
                  file=stream)  # fmt: skip
            return FAILED
        print(f"[goto] goal ({x:.2f}, {y:.2f}) accepted", file=stream)
        t0 = time.monotonic()
        done: list[tuple[int, M.NavigateToPose_Result] | None] = []
        waiter = threading.Thread(target=lambda: done.append(client.result(gid, timeout_s=1e6)), daemon=True)
        waiter.start()
        while waiter.is_alive():
            waiter.join(0.1)
            late = timeout_s > 0 and time.monotonic() - t0 > timeout_s
            if (stop.is_set() or late) and not done:
                why = "interrupted" if stop.is_set() else f"no result within {timeout_s:.0f} s"
                print(f"\n[goto] {why}: canceling the goal", file=stream)
                client.stop = threading.Event()  # the cancel and the result still get their answers
                client.cancel(gid)
                waiter.join(10.0)
                break
        outcome = done[0] if done else None
        if outcome is None:
            print("\nhybridnav ros2 goto: no result from the server", file=stream)
            return FAILED
        status, result = outcome
        why = f": {result.error_msg} (error_code {result.error_code})" if result.error_msg or result.error_code else ""
        print(f"\n[goto] {A.STATUS_NAMES.get(status, status)}{why} after {time.monotonic() - t0:.1f} s",
              file=stream)  # fmt: skip
        return OK if status == A.SUCCEEDED else FAILED
    finally:
        node.close()
