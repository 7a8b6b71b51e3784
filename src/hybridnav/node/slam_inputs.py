"""What a live SLAM node takes in: the odometry samples, interpolated at a scan's stamp (:class:`Odometry`), and the
scans it keeps: each scan's returns (base frame) and its rays without a return, made from the ranges when the map
wants them, so a long drive keeps its ranges, not every scan's points (:class:`BuiltScans`)."""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, overload

import numpy as np

from hybridnav.geometry import between, compose
from hybridnav.types import Pose2D


class BuiltScans:
    """A live drive's scans as the map wants them, computed from the drive's own ranges (float32, NaN where a
    reading could not be trusted, ``range_max`` for no return) each time one is asked for, not kept: the node's
    memory then grows by its keyframes (their points) and 4 bytes per beam per scan, not by every scan's points.
    ``points[i]``: scan ``i``'s returns closer than ``hi`` (m) in the base frame; ``free[i]``: its no-return rays'
    ends, ``length`` (m) out (none when 0)."""

    def __init__(self, builder: Any, mount: tuple[float, float]) -> None:
        self.builder, self.mount = builder, mount
        self.hi = math.inf
        self.length = 0.0
        self.points = _Lazy(self, self._points)
        self.free = _Lazy(self, self._free)
        self._kept: dict[int, np.ndarray] = {}

    def kept_free(self, i: int) -> np.ndarray:
        """``free[i]``, kept once asked for (a keyframe's, which every map render wants)."""
        if i not in self._kept:
            self._kept[i] = self._free(i)
        return self._kept[i]

    def __len__(self) -> int:
        return len(self.builder.times)

    def _points(self, i: int) -> np.ndarray:
        b = self.builder
        r = b.ranges[i].astype(np.float64)
        ok = np.isfinite(r) & (r > b.range_min) & (r < self.hi)
        a = b.angles[ok]
        return np.column_stack((self.mount[0] + r[ok] * np.cos(a), self.mount[1] + r[ok] * np.sin(a)))

    def _free(self, i: int) -> np.ndarray:
        b = self.builder
        if self.length <= 0:
            return np.zeros((0, 2))
        a = b.angles[b.ranges[i] >= b.range_max]
        return np.column_stack((self.mount[0] + self.length * np.cos(a), self.mount[1] + self.length * np.sin(a)))


class _Lazy(Sequence[np.ndarray]):
    """A read-only sequence whose items :class:`BuiltScans` computes when asked."""

    def __init__(self, scans: BuiltScans, get: Callable[[int], np.ndarray]) -> None:
        self._scans, self._get = scans, get

    def __len__(self) -> int:
        return len(self._scans)

    @overload
    def __getitem__(self, i: int) -> np.ndarray: ...

    @overload
    def __getitem__(self, i: slice) -> list[np.ndarray]: ...

    def __getitem__(self, i: int | slice) -> np.ndarray | list[np.ndarray]:
        if isinstance(i, slice):
            return [self._get(k) for k in range(*i.indices(len(self)))]
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"scan {i} of {n}")
        return self._get(i % n)


class Odometry:
    """The newest odometry samples (odom frame; stamps on the node's clock, s), safe across threads."""

    def __init__(self, keep: int = 400) -> None:
        self._odom: deque[tuple[float, np.ndarray]] = deque(maxlen=keep)
        self._new = threading.Condition()  # notified on each sample

    def add(self, pose: Pose2D, stamp: float) -> None:
        """The odometry pose at ``stamp``; a non-finite one is a ValueError."""
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta, stamp)):
            raise ValueError(f"odometry pose {pose} at {stamp} is not finite")
        with self._new:
            self._odom.append((stamp, np.array([pose.x, pose.y, pose.theta])))
            self._new.notify_all()

    def wait(self, t: float, timeout_s: float, stop: threading.Event) -> bool:
        """Wait up to ``timeout_s`` (wall clock; less once ``stop`` is set) for a sample at or after ``t``; whether
        one came. A scan and the odometry of its instant arrive on two topics in either order: matching a scan
        with the odometry of the step before puts it one step (up to the turn rate x the period) off."""
        deadline = time.monotonic() + timeout_s
        with self._new:
            while not (self._odom and self._odom[-1][0] >= t):
                left = deadline - time.monotonic()
                if left <= 0 or stop.is_set():
                    return False
                self._new.wait(min(left, 0.05))
        return True

    def at(self, t: float) -> np.ndarray | None:
        """The odometry pose at ``t``, interpolated between the samples around it (the newest one within 0.2 s
        after it); None when there is none close enough."""
        hist = list(self._odom)
        if not hist:
            return None
        if t >= hist[-1][0]:
            return hist[-1][1].copy() if t - hist[-1][0] <= 0.2 else None
        for (t0, p0), (t1, p1) in zip(hist[:-1], hist[1:], strict=True):
            if t0 <= t <= t1:
                a = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
                d = between(p0, p1)
                out: np.ndarray = compose(p0, a * d)
                return out
        return hist[0][1].copy() if hist[0][0] - t <= 0.2 else None
