"""A simple scripted controller: steer toward the goal, pushed away from close LiDAR returns.

Not the paper's method: a baseline for the demo and for tests, that needs the true pose of robot and goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GoToGoalController:
    """Potential-field go-to-goal: attraction to the goal, repulsion from ranges below ``influence_m``.

    Returns normalized actions (v, w) in [-1, 1]^2 for the env (Eq. 1 scaling happens in the env).
    """

    influence_m: float = 0.7
    repulsion_gain: float = 0.35
    turn_gain: float = 1.6
    slow_range_m: float = 0.45

    def act(self, pose: np.ndarray, goal: np.ndarray, ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """``pose`` [x, y, theta] and ``goal`` [x, y] in the map frame (m, rad); ``ranges`` (k,) metres at
        ``angles`` (k,) rad in the robot frame (inf/0 = no return)."""
        x, y, th = (float(v) for v in pose)
        bearing = math.atan2(goal[1] - y, goal[0] - x) - th
        fx, fy = math.cos(bearing), math.sin(bearing)
        r = np.asarray(ranges, dtype=np.float64)
        valid = np.isfinite(r) & (r > 0.0)
        # returns from the target itself (around the goal bearing, about as far as the goal) do not repel
        dist = math.hypot(goal[0] - x, goal[1] - y)
        off = np.abs(np.arctan2(np.sin(angles - bearing), np.cos(angles - bearing)))
        valid &= ~((off < math.radians(30)) & (r > dist - 0.3))
        close = valid & (r < self.influence_m)
        if close.any():
            push = (1.0 / r[close] - 1.0 / self.influence_m) * self.repulsion_gain
            fx -= float(np.sum(push * np.cos(angles[close])))
            fy -= float(np.sum(push * np.sin(angles[close])))
        heading = math.atan2(fy, fx)
        front = valid & (np.abs(np.arctan2(np.sin(angles), np.cos(angles))) < math.radians(35))
        front_min = float(r[front].min()) if front.any() else math.inf
        w = float(np.clip(self.turn_gain * heading / math.pi * 2.0, -1.0, 1.0))
        v = max(0.0, math.cos(heading)) * min(1.0, front_min / self.slow_range_m)
        if abs(heading) > math.radians(70):
            v = 0.0
        return np.array([v, w], dtype=np.float32)
