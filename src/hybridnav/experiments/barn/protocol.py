"""The BARN protocol and its score, as the challenge's own scripts define them (``run.py``, ``report_test.py``).

- The robot starts at (-2.25, 3.0) facing +y (pi/2); the goal is 10 m ahead, (-2.25, 13.0); a run succeeds when the
  robot's centre comes within 1 m of it.
- The clock starts when the robot has moved 0.1 m from its start; a run that has not reached the goal 100 s later
  is a timeout. (A robot that never moves 0.1 m times out 100 s after its start.)
- Any contact of the robot's body with an obstacle ends the run as a collision.
- The score of a run is ``success * OT / clip(AT, 2 OT, 8 OT)``: AT the time taken (s, from the clock's start), OT
  the optimal time, the length of start -> the dataset's path cells -> goal at 2 m/s. The cells are converted with
  the challenge's own offsets (``x = 0.15 r - 4.575``, ``y = 0.15 c + 5.075``) so that OT is the challenge's.
- A method's figure is the mean over worlds of each world's mean over its runs.

Frames: Gazebo's world frame, m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: the start pose (x, y, heading) and the goal (m, rad), since the challenge's 2024-02-04 revision
START = (-2.25, 3.0, math.pi / 2)
GOAL = (-2.25, 13.0)
#: success radius around the goal (m)
GOAL_RADIUS_M = 1.0
#: the time limit from the clock's start (s)
TIME_LIMIT_S = 100.0
#: the clock starts when the robot is this far from its start (m)
CLOCK_START_M = 0.1
#: the speed the optimal time assumes (m/s)
OPTIMAL_SPEED_MPS = 2.0
#: the score's clip of the time taken, in optimal times (the 2 OT lower end since 2024-02; 4 OT before)
CLIP_LOW, CLIP_HIGH = 2.0, 8.0
#: the challenge's local test set: worlds 0, 6, ..., 294
TEST_WORLDS = tuple(range(0, 300, 6))


def path_to_world(cells: np.ndarray) -> np.ndarray:
    """The dataset's path cells (K, 2) of (row, column) as Gazebo (x, y) (m), with the challenge's conversion."""
    c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return np.stack([0.15 * c[:, 0] - 4.575, 0.15 * c[:, 1] + 5.075], axis=1)


def optimal_time_s(cells: np.ndarray) -> float:
    """OT (s): the length of start -> the path's cells -> goal, at :data:`OPTIMAL_SPEED_MPS`."""
    pts = np.concatenate([[START[:2]], path_to_world(cells), [GOAL]])
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) / OPTIMAL_SPEED_MPS


def run_score(success: bool, time_s: float, optimal_s: float) -> float:
    """One run's score: ``success * OT / clip(AT, 2 OT, 8 OT)`` (0 for a failed run; at most 0.5)."""
    if not success:
        return 0.0
    if not (math.isfinite(time_s) and optimal_s > 0):
        raise ValueError(f"a successful run needs a finite time and a positive optimal time, got {time_s}, {optimal_s}")
    return optimal_s / min(max(time_s, CLIP_LOW * optimal_s), CLIP_HIGH * optimal_s)


@dataclass
class RunClock:
    """The protocol's clock and end rules, fed the robot's true position each control step."""

    dt_s: float
    #: sim time (s) when the clock started, None before the robot moved :data:`CLOCK_START_M`
    started_s: float | None = None
    t_s: float = 0.0

    def step(self, xy: tuple[float, float], collided: bool) -> str | None:
        """Advance one control period to the robot's position ``xy``; the run's outcome once it has ended
        (``success``, ``collision``, ``timeout``), else None. A collision counts before a success in the same step."""
        self.t_s += self.dt_s
        if self.started_s is None and math.hypot(xy[0] - START[0], xy[1] - START[1]) >= CLOCK_START_M:
            self.started_s = self.t_s
        if collided:
            return "collision"
        if math.hypot(xy[0] - GOAL[0], xy[1] - GOAL[1]) < GOAL_RADIUS_M:
            return "success"
        if self.elapsed_s >= TIME_LIMIT_S:
            return "timeout"
        return None

    def after_step(self, info: dict[str, Any], ended: bool) -> str | None:
        """:meth:`step` on an env step's ``info`` (the true pose, the contact); when the env ended the episode
        (``ended``) before the protocol did, the env's own outcome."""
        xy = info["pose"][:2]
        outcome = self.step((float(xy[0]), float(xy[1])), bool(info["collision"]))
        if outcome is None and ended:
            outcome = "success" if info["success"] else "collision" if info["collision"] else "timeout"
        return outcome

    @property
    def elapsed_s(self) -> float:
        """Time on the clock (s): since the robot moved :data:`CLOCK_START_M`, else since the start."""
        return self.t_s - (self.started_s if self.started_s is not None else 0.0)


def world_means(values: dict[int, list[float]]) -> float:
    """The mean over worlds of each world's mean over its runs (the challenge's figure)."""
    if not values:
        return math.nan
    return float(np.mean([np.mean(v) for v in values.values()]))
