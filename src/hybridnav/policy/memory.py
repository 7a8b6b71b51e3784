"""Memory for a policy that sees only [Target, scan]: the previous scan, and where the target was last seen,
carried along by odometry.

A memoryless policy cannot tell which way to go around a cylinder that hides the target, whether it has already
looked around, or whether an obstacle is coming at it (docs/learning.md: what the learned policies miss on map2
and map3). :class:`TargetMemory` adds ``k + 5`` numbers to the observation, computed from what the robot itself
knows (the camera's target column, the LiDAR, its own motion):

``[prev_1 .. prev_k, known, x / r_max, y / r_max, age / horizon, elapsed / episode]``

- ``prev``: the previous period's normalized ranges, beam for beam (equal to the current ones in an episode's
  first period), from which a return's rate of approach can be read;
- ``known``: 1 once the target has been seen this episode, else 0;
- ``(x, y)``: the target's last seen position in the robot frame now (m, x ahead, y left), divided by the LiDAR's
  max range and clipped to [-1, 1]. When the target is seen, its bearing comes from the image column (pinhole
  camera on the robot's axis) and its distance from the LiDAR beam nearest that bearing (the max range where the
  beam returns nothing); while it is out of view, the point is moved by the robot's own motion (odometry), so it
  stays put in the world;
- ``age``: seconds since it was last seen, over ``horizon_s`` and clipped to 1 (1 also when never seen);
- ``elapsed``: seconds since the episode began, over ``episode_s`` and clipped to 1.

The same class runs in the vectorized env (batched over robots, odometry from the simulator's poses) and in the
deployable :class:`~hybridnav.navigation.policy.PolicyNavigator` (one robot, odometry from the measured pose).
"""

from __future__ import annotations

import numpy as np

from hybridnav.geometry import wrap_angles

#: entries :class:`TargetMemory` appends to the observation after the previous scan's ``k`` ranges
MEMORY_FEATURES = 5


def memory_size(beams: int) -> int:
    """How many entries the memory appends to an observation with ``beams`` LiDAR ranges."""
    return beams + MEMORY_FEATURES


class TargetMemory:
    """The memory features of ``n`` robots (see the module docstring); :meth:`update` once per control period."""

    def __init__(
        self,
        n: int,
        beam_angles: np.ndarray,
        max_range_m: float,
        hfov_rad: float,
        horizon_s: float = 10.0,
        episode_s: float = 50.0,
    ) -> None:
        """``beam_angles``: the observation's LiDAR beam angles (rad, robot frame, counter-clockwise from ahead);
        ``max_range_m``: the LiDAR's max range (an observation range of 1.0); ``hfov_rad``: the camera's horizontal
        field of view."""
        if n < 1 or not max_range_m > 0 or not 0 < hfov_rad < np.pi or horizon_s <= 0 or episode_s <= 0:
            raise ValueError("TargetMemory needs n >= 1, max_range_m > 0, 0 < hfov_rad < pi and positive horizons")
        self.n = n
        self.angles = wrap_angles(beam_angles).astype(np.float64)
        self.k = len(self.angles)
        self.max_r = float(max_range_m)
        self.tan_half = float(np.tan(hfov_rad / 2.0))
        self.horizon_s = float(horizon_s)
        self.episode_s = float(episode_s)
        self.xy = np.zeros((n, 2))
        self.known = np.zeros(n, dtype=np.bool_)
        self.age_s = np.zeros(n)
        self.elapsed_s = np.zeros(n)
        self.prev = np.ones((n, self.k), dtype=np.float32)
        self.cur = np.ones((n, self.k), dtype=np.float32)

    @property
    def size(self) -> int:
        """Entries of :meth:`features` per robot."""
        return memory_size(self.k)

    def reset(self, obs: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Start a new episode for the robots where ``mask`` (all when None) from their first observations
        ``obs`` (N, >= 1 + k; rows outside ``mask`` are ignored)."""
        m = np.ones(self.n, dtype=np.bool_) if mask is None else np.asarray(mask, dtype=np.bool_)
        self.xy[m] = 0.0
        self.known[m] = False
        self.age_s[m] = 0.0
        self.elapsed_s[m] = 0.0
        o = np.asarray(obs, dtype=np.float32).reshape(self.n, -1)
        self.prev[m] = o[m, 1 : 1 + self.k]
        self.cur[m] = o[m, 1 : 1 + self.k]
        first = np.array(o[:, : 1 + self.k])
        first[~m, 0] = 2.0  # not a sighting: only the restarted robots look
        self.see(first)

    def bearing(self, column: np.ndarray) -> np.ndarray:
        """The bearing (rad, robot frame, left positive) of image columns in [-1, 1] (-1 = left edge)."""
        return np.asarray(-np.arctan(np.asarray(column, dtype=np.float64) * self.tan_half))

    def move(self, motion: np.ndarray, dt_s: float) -> None:
        """Carry the remembered points along the robots' ``motion`` (N, 3 robot-frame dx, dy, dtheta) over
        ``dt_s`` seconds, before this period's sighting is taken."""
        m = np.asarray(motion, dtype=np.float64).reshape(self.n, 3)
        px, py = self.xy[:, 0] - m[:, 0], self.xy[:, 1] - m[:, 1]
        c, s = np.cos(m[:, 2]), np.sin(m[:, 2])
        self.xy[:, 0] = c * px + s * py
        self.xy[:, 1] = -s * px + c * py
        self.age_s += dt_s
        self.elapsed_s += dt_s

    def see(self, obs: np.ndarray) -> None:
        """Take the sightings of this period from observations (N, >= 1 + k): Target in column 0 (in [-1, 1]
        when seen), the k normalized ranges after it."""
        o = np.asarray(obs, dtype=np.float64).reshape(self.n, -1)
        col = o[:, 0]
        seen = np.abs(col) <= 1.0
        if not seen.any():
            return
        idx = np.flatnonzero(seen)
        b = self.bearing(col[idx])
        diff = np.abs(wrap_angles(b[:, None] - self.angles[None, :]))
        beam = np.argmin(diff, axis=1)
        r = np.clip(o[idx, 1 + beam], 0.0, 1.0) * self.max_r
        self.xy[idx, 0] = r * np.cos(b)
        self.xy[idx, 1] = r * np.sin(b)
        self.known[idx] = True
        self.age_s[idx] = 0.0

    def features(self) -> np.ndarray:
        """The (N, k + 5) float32 features of the module docstring."""
        out = np.empty((self.n, self.size), dtype=np.float32)
        k = self.k
        out[:, :k] = self.prev
        out[:, k] = self.known
        out[:, k + 1 : k + 3] = np.clip(self.xy / self.max_r, -1.0, 1.0) * self.known[:, None]
        out[:, k + 3] = np.where(self.known, np.minimum(self.age_s / self.horizon_s, 1.0), 1.0)
        out[:, k + 4] = np.minimum(self.elapsed_s / self.episode_s, 1.0)
        return out

    def step(self, obs: np.ndarray, motion: np.ndarray, dt_s: float) -> np.ndarray:
        """The next period: :meth:`move` by ``motion``, keep the last scan, :meth:`see` ``obs``; the
        :meth:`features`."""
        self.move(motion, dt_s)
        o = np.asarray(obs, dtype=np.float32).reshape(self.n, -1)
        self.prev[:] = self.cur
        self.cur[:] = o[:, 1 : 1 + self.k]
        self.see(o)
        return self.features()
