"""Small typed values shared by navigators, planners and the ROS bridge (frozen; SI units, map frame)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the map frame: x, y (m), theta (rad, counter-clockwise from +x)."""

    x: float
    y: float
    theta: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])

    @staticmethod
    def from_array(a: np.ndarray) -> Pose2D:
        return Pose2D(float(a[0]), float(a[1]), float(a[2]) if len(a) > 2 else 0.0)


@dataclass(frozen=True)
class Twist:
    """A velocity command in the robot frame: v (m/s, forward), w (rad/s, counter-clockwise)."""

    v: float = 0.0
    w: float = 0.0

    def clamped(self, min_v: float, max_v: float, max_w: float) -> Twist:
        """This command within the limits; NaN becomes 0 (a command is never NaN)."""
        v = 0.0 if not math.isfinite(self.v) else min(max(self.v, min_v), max_v)
        w = 0.0 if not math.isfinite(self.w) else min(max(self.w, -max_w), max_w)
        return Twist(v, w)


@dataclass(frozen=True)
class LaserScan:
    """One 2D LiDAR scan: ``ranges`` (k,) in m at ``angles`` (k,) rad in the robot frame, measured from the
    LiDAR at (``origin_x_m``, ``origin_y_m``) in the robot frame (its mount; beams parallel to the robot frame's
    axes); a non-finite range or one outside [range_min, range_max] means no return."""

    ranges: np.ndarray
    angles: np.ndarray
    range_min: float
    range_max: float
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0

    def valid(self) -> np.ndarray:
        """Boolean (k,): the beams with a return."""
        r = self.ranges
        return np.asarray(np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max))

    def points(self) -> np.ndarray:
        """The returns (m, 2) as points in the robot frame (m), beams without a return left out."""
        ok = self.valid()
        r = np.asarray(self.ranges, dtype=np.float64)[ok]
        a = np.asarray(self.angles, dtype=np.float64)[ok]
        return np.stack([self.origin_x_m + r * np.cos(a), self.origin_y_m + r * np.sin(a)], axis=1)


@dataclass(frozen=True)
class Path:
    """A planned path: ``points`` (P, 2) in the map frame (m), from start to goal."""

    points: np.ndarray
    cost: float = 0.0
    expansions: int = 0

    @property
    def length_m(self) -> float:
        if len(self.points) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.points, axis=0).T)))


@dataclass(frozen=True)
class NavObservation:
    """What a navigator sees each control step.

    ``pose`` is the robot's pose as measured (ground truth in simulation; odometry/AMCL on a robot; a navigator's
    pose source may corrupt it); ``velocity`` the current (v, w); ``target_column`` the target's centre in the
    image normalized to [-1, 1] or None when not seen; ``frame`` the camera image when available.
    """

    scan: LaserScan
    pose: Pose2D
    velocity: Twist = field(default_factory=Twist)
    target_column: float | None = None
    frame: np.ndarray | None = None
    time_s: float = 0.0
