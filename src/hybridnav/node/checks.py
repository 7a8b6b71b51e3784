"""What the navigator node's inputs must do to be trusted over time, beyond each message on its own.

- Scans and odometry come in the order of their stamps. A stamp a little before the last one is out of order: the
  message is dropped (a scan stops the robot until a good one comes, as any rejected scan does). A stamp more than
  ``loop_s`` before the last one starts a new time line (a bag looped, a simulator restarted): taken, and said.
- Odometry does not jump: two consecutive poses farther apart than the robot could drive between their stamps,
  plus ``jump_m``, are a jump (wheel slip, a teleport, a reset odometry): said, and the robot stops until the next
  odometry that follows on.
- The node's clock goes forward. When it jumps back, what arrived on the old time line is not fresh any more.
Each check returns why (a sentence for the log), or None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hybridnav.types import Pose2D


@dataclass
class InputChecks:
    """The checks' state: the last stamps (s), the last odometry pose, the node clock's last value."""

    #: the robot's top speed (m/s) and turn rate (rad/s)
    max_speed_mps: float
    max_turn_radps: float
    loop_s: float = 1.0
    jump_m: float = 0.3
    jump_rad: float = 0.5

    def __post_init__(self) -> None:
        self._scan_stamp: float | None = None
        self._odom_stamp: float | None = None
        self._odom: tuple[Pose2D, float] | None = None
        self._now: float | None = None

    def _order(self, last: float | None, stamp: float | None, what: str) -> tuple[str | None, bool]:
        """(why the message is out of order or None, whether a new time line starts)."""
        if stamp is None or last is None or stamp >= last:
            return None, False
        back = last - stamp
        if back > self.loop_s:
            return (
                f"{what} stamps jumped back {back:.1f} s (a bag looped, a simulator restarted): a new time line",
                True,
            )
        return f"{what} out of order: stamped {1e3 * back:.0f} ms before the last one; dropped", False

    def scan(self, stamp: float | None) -> tuple[str | None, bool]:
        """A scan stamped ``stamp`` (s; None: unstamped): (why, new time line). A dropped scan keeps the last stamp."""
        why, new_line = self._order(self._scan_stamp, stamp, "LaserScan")
        if why is None or new_line:
            self._scan_stamp = stamp if stamp is not None else self._scan_stamp
        return why, new_line

    def odom(self, pose: Pose2D, stamp: float | None, t: float) -> tuple[str | None, str | None, bool]:
        """An odometry pose stamped ``stamp`` (None: unstamped; its arrival ``t`` on the node clock counts then):
        (why it is dropped: out of order; what to say: a new time line or a jump; whether it jumped). A jump is
        taken as the new reference."""
        why, new_line = self._order(self._odom_stamp, stamp, "Odometry")
        if why is not None and not new_line:
            return why, None, False
        self._odom_stamp = stamp if stamp is not None else self._odom_stamp
        when = stamp if stamp is not None else t
        said, jumped = why, False
        if self._odom is not None and not new_line:
            last, t0 = self._odom
            dt = max(when - t0, 0.0)
            d = math.hypot(pose.x - last.x, pose.y - last.y)
            turn = abs(math.remainder(pose.theta - last.theta, 2.0 * math.pi))
            if d > self.max_speed_mps * dt + self.jump_m or turn > self.max_turn_radps * dt + self.jump_rad:
                jumped = True
                said = (
                    f"odometry jumped {d:.2f} m / {math.degrees(turn):.0f} deg in {dt:.2f} s (wheel slip, a teleport?):"
                    " the robot stops until it follows on"
                )
        self._odom = (pose, when)
        return None, said, jumped

    def clock(self, now: float) -> str | None:
        """The node clock at a tick: why it went back, or None."""
        last, self._now = self._now, now
        if last is not None and now < last:
            return f"the node's clock jumped back {last - now:.2f} s (a bag looped, a simulator restarted)"
        return None
