"""What the navigator node's inputs must do to be trusted over time, beyond each message on its own.

- Scans and odometry come in the order of their stamps. A stamp a little before the last one is out of order: the
  message is dropped (a scan stops the robot until a good one comes, as any rejected scan does). A stamp more than
  ``loop_s`` before the last one starts a new time line (a bag looped, a simulator restarted): taken, and said.
- Odometry does not jump: two consecutive poses farther apart than the robot could drive between their stamps,
  plus ``jump_m``, are a jump (wheel slip, a teleport, a reset odometry): said, and the robot stops until the next
  odometry that follows on.
- The node's clock goes forward. When it jumps back, what arrived on the old time line is not fresh any more.
- The scan rate holds: once it is known (the median interval of the first scans), a rate that falls below
  ``1 / rate_change`` of it or rises above ``rate_change`` times it over a window is said, once per change (the
  navigator acts on what comes: a scan older than ``timeout_s`` stops the robot).
- Frames: a scan or odometry child frame that is world-fixed (the map, odom) is wrong and dropped; a scan without
  a frame is taken as the LiDAR of the robot profile; a map in another frame than ``map_frame`` is dropped.
Each check returns why (a sentence for the log), or None.
"""

from __future__ import annotations

import math
from collections import deque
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
    #: the factor of a scan rate change that is said
    rate_change: float = 1.6
    #: scans that set the known rate, and the window (s of wall clock) the current rate is taken over
    rate_scans: int = 30
    rate_window_s: float = 1.0

    def __post_init__(self) -> None:
        self._scan_stamp: float | None = None
        self._odom_stamp: float | None = None
        self._odom: tuple[Pose2D, float] | None = None
        self._now: float | None = None
        self._arrivals: deque[float] = deque(maxlen=2000)
        self._rate_hz: float | None = None
        self._changing = False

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

    def scan_rate(self, wall: float) -> str | None:
        """A scan arrived at ``wall`` (s, a monotonic clock): why the rate changed (once per change, when a whole
        window has the new rate), or None."""
        a = self._arrivals
        a.append(wall)
        if self._rate_hz is None:
            if len(a) >= self.rate_scans:
                self._rate_hz = _median_rate(list(a))
            return None
        while len(a) > 1 and a[0] < wall - self.rate_window_s:
            a.popleft()
        if wall - a[0] < 0.9 * self.rate_window_s:  # the window is not full (after a gap or a change): wait
            return None
        now = (len(a) - 1) / max(a[-1] - a[0], 1e-9)
        was = self._rate_hz
        if not (was > 0 and (now > self.rate_change * was or now < was / self.rate_change)):
            self._changing = False  # a gap or a burst that passed, not a new rate
            return None
        if not self._changing:  # the window straddles the change: measure the new rate on a window of its own
            self._changing = True
            while len(a) > 1:
                a.popleft()
            return None
        self._rate_hz, self._changing = now, False
        how = "rose" if now > was else "fell"
        return (f"LaserScan rate {how} from {was:.1f} Hz to {now:.1f} Hz (the sensor, its driver or the network);"
                " the navigator acts on the newest scan and stops when one is older than timeout_s")  # fmt: skip


def _median_rate(times: list[float]) -> float:
    d = sorted(b - a for a, b in zip(times, times[1:], strict=False))
    mid = d[len(d) // 2] if d else 0.0
    return 1.0 / mid if mid > 0 else 0.0


#: frames fixed in the world, which no sensor reading is taken in
WORLD_FRAMES = frozenset({"map", "odom", "world", "earth"})


def scan_frame(frame_id: str, map_frame: str) -> tuple[str | None, bool]:
    """A LaserScan's ``frame_id``: (what to say or None, whether the scan is dropped)."""
    f = frame_id.lstrip("/")
    if not f:
        return "LaserScan has no frame_id: taken as the LiDAR where the robot profile mounts it", False
    if f in WORLD_FRAMES | {map_frame}:
        return (f"LaserScan in the world-fixed frame {f!r}: a scan is in its sensor's frame (base_scan, laser ...);"
                " dropped, the robot stops until a good one", True)  # fmt: skip
    return None, False


def odom_frames(frame_id: str, child: str, map_frame: str) -> tuple[str | None, bool]:
    """An Odometry's ``frame_id`` and ``child_frame_id``: (what to say or None, whether it is dropped)."""
    f, c = frame_id.lstrip("/"), child.lstrip("/")
    if c and (c in WORLD_FRAMES | {map_frame} or c == f):
        return (f"Odometry of the frame {c!r} in {f!r}: its child_frame_id must be the robot's (base_link, "
                "base_footprint); dropped, the robot stops until good odometry", True)  # fmt: skip
    if f == map_frame:
        return (f"Odometry in the map frame {f!r} (a localized pose, not odometry?): taken as odometry, which the "
                "node localizes again", False)  # fmt: skip
    return None, False


def map_frame_of(frame_id: str, map_frame: str) -> str | None:
    """Why an OccupancyGrid in ``frame_id`` is dropped, or None."""
    f = frame_id.lstrip("/")
    if f and f != map_frame:
        return (
            f"OccupancyGrid in frame {f!r}, not the node's map_frame {map_frame!r}: dropped (set the parameter"
            f" map_frame to {f!r} if that is where goals and the map live)"
        )
    return None
