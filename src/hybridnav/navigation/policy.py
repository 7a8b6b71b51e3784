"""The learned end-to-end navigator: a deployable numpy policy driving from [Target, scan] (paper Eq. 3).

It ignores the map: its whole input is the target's image column and the LiDAR ranges, plus, for a policy trained
with the memory observation, the previous scan and where the target was last seen, carried along by the robot's
own motion (:class:`~hybridnav.policy.memory.TargetMemory`: the change of the measured pose between calls, which
on a robot is its odometry). It runs unchanged on a robot (the ROS node) and in any simulator.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from hybridnav.geometry import between_all
from hybridnav.perception.detectors import Detector, TargetFinder
from hybridnav.policy import NumpyPolicy, PolicyError
from hybridnav.policy.memory import TargetMemory
from hybridnav.robot import TURTLEBOT3_BURGER, BodyConfig, RobotConfig
from hybridnav.types import LaserScan, NavObservation, Twist
from hybridnav.world.maps import WorldMap


def nearest_beams(scan_angles: np.ndarray, want: np.ndarray) -> np.ndarray:
    """For each angle in ``want`` (rad), the index of the scan beam nearest to it (angles wrap at 2 pi).

    A scanner's angles do not change between scans, so the answer is cached per (scan angles, wanted angles)."""
    a = np.ascontiguousarray(scan_angles, dtype=np.float64)
    w = np.ascontiguousarray(want, dtype=np.float64)
    return _nearest_beams(a.tobytes(), w.tobytes())


@functools.lru_cache(maxsize=16)
def _nearest_beams(scan_angles: bytes, want: bytes) -> np.ndarray:
    a = np.frombuffer(scan_angles, dtype=np.float64)
    w = np.frombuffer(want, dtype=np.float64)
    out: np.ndarray = np.argmin(np.abs(np.angle(np.exp(1j * (w[:, None] - a[None, :])))), axis=1)
    out.flags.writeable = False
    return out


class PolicyNavigator:
    """Runs a :class:`NumpyPolicy`; the scan is resampled to the policy's beam count if it differs.

    Range handling matches the simulator's observation: ``inf`` / beyond max range -> 1.0 (no return); ``NaN``
    (a broken reading) is taken as the minimum range and negative values (``-inf`` included) as 0, i.e. as an
    obstacle, which is the safe reading.
    """

    def __init__(
        self,
        policy: NumpyPolicy,
        robot: RobotConfig = TURTLEBOT3_BURGER,
        slope: float = 1.0,
        override: ObstacleOverride | None = None,
        detector: Detector | None = None,
        target_absent_value: float | None = None,
    ) -> None:
        """``robot``: its limits scale the policy's actions (Eq. 1), its LiDAR's max range normalizes the scan;
        ``target_absent_value``: Target when the target is not seen (default: the policy's own, from its file's
        metadata, else 2.0 as :class:`~hybridnav.sim.config.ObservationConfig`)."""
        if not 0.0 < slope <= 1.0:
            raise PolicyError(f"tanh slope must be in (0, 1], got {slope}")
        self.policy = policy
        self.robot = robot
        self.v_lim = (robot.body.min_v_mps, robot.body.max_v_mps)
        self.w_max = robot.body.max_w_radps
        self.max_range_m = robot.lidar.max_range_m
        if target_absent_value is None:
            target_absent_value = float(policy.meta.get("target_absent_value", 2.0))
        self.absent = target_absent_value
        self.slope = slope
        self.override = override
        #: finds Target in the camera frame when given one (else the observation's column is used)
        self.finder = TargetFinder(detector)
        self.beams = policy.beams
        #: the policy's beam angles (rad, robot frame): evenly spaced from 0 (ahead), counter-clockwise
        self._angles = np.arange(self.beams) * (2.0 * np.pi / self.beams)
        self.mode = "policy"
        #: the memory a memory policy reads (None for the paper's memoryless [Target, scan])
        self.memory = TargetMemory(1, self._angles, self.max_range_m, robot.hfov_rad) if policy.memory else None
        self._last: tuple[np.ndarray, float] | None = None  # (pose, time) of the last observation

    def reset(self, goal: tuple[float, float], world: WorldMap, rng: np.random.Generator) -> None:
        """Nothing to plan: the policy needs no goal coordinates and no map; the memory is cleared."""
        self.mode = "policy"
        self._last = None

    def observation(self, obs: NavObservation) -> np.ndarray:
        """The Eq. 3 vector ``[Target, r_1/r_max, ..., r_k/r_max]`` for this step."""
        r = np.asarray(obs.scan.ranges, dtype=np.float64)
        if r.size == 0:
            raise PolicyError("empty LiDAR scan")
        r = np.where(np.isnan(r), obs.scan.range_min, r)
        r = np.clip(r, 0.0, self.max_range_m) / self.max_range_m  # -inf / negative: 0 (an obstacle), inf: 1
        r = r[nearest_beams(obs.scan.angles, self._angles)]  # identity when the scan is the policy's layout
        col = self.finder.column(obs)
        t = self.absent if col is None else float(np.clip(col, -1.0, 1.0))
        core = np.concatenate([[t], r]).astype(np.float64)
        if self.memory is None:
            return core
        return np.concatenate([core, self._remember(core, obs)])

    def _remember(self, core: np.ndarray, obs: NavObservation) -> np.ndarray:
        """Update the memory with this observation (once per control period) and return its features. A gap of
        more than 1.5 control periods since the last call (the hybrid's map drove in between) keeps the target's
        point, moved by the whole motion, but takes no rate of approach from the stale scan."""
        assert self.memory is not None
        pose = np.array([obs.pose.x, obs.pose.y, obs.pose.theta], dtype=np.float64)
        if not np.all(np.isfinite(pose)):
            raise PolicyError(f"the memory policy needs a finite pose (odometry), got {pose.tolist()}")
        mem = self.memory
        if self._last is None:
            mem.reset(core[None, :])
        else:
            last_pose, last_t = self._last
            dt = obs.time_s - last_t if obs.time_s > last_t else self.robot.dt_s
            mem.step(core[None, :], between_all(last_pose[None, :], pose[None, :]), dt)
            if dt > 1.5 * self.robot.dt_s:
                mem.prev[:] = mem.cur
        self._last = (pose, obs.time_s)
        feats: np.ndarray = mem.features()[0].astype(np.float64)
        return feats

    def act(self, obs: NavObservation) -> Twist:
        """The policy's command (Eq. 1 scaled to m/s, rad/s), or Algorithm 1's override near an obstacle."""
        o = self.observation(obs)  # also validates the scan before either command is made
        lo, hi = self.v_lim
        if self.override is not None:
            cmd = self.override.command(obs.scan)
            if cmd is not None:
                self.mode = "policy:avoid"
                return cmd.clamped(lo, hi, self.w_max)
        self.mode = "policy"
        a = self.policy.act(o, self.slope)
        return Twist(float(lo + (a[0] + 1.0) * 0.5 * (hi - lo)), float(a[1]) * self.w_max)


@dataclass(frozen=True)
class ObstacleOverride:
    """The paper's obstacle avoidance on top of the policy (Algorithm 1, Eqs. 10-11).

    ``samples`` (c, even) ranges are taken evenly around the robot, index 0 straight behind (angle -pi) and rising
    counter-clockwise, so index c/2 is straight ahead. When the smallest is below ``threshold_m`` (z), the command
    is ``v = v_mps`` (the paper: 0.22 m/s) and ``w = omega[argmin]`` from Eq. 11's table instead of the policy's:
    ``[0, phi, 2 phi, ..., (c/2 - 1) phi, 2.5, -(c/2 - 1) phi, ..., -phi]`` rad/s with ``phi = 2.5 / (c/2)``: an
    obstacle behind changes nothing, one on the right turns left, harder the closer it is to straight ahead, one
    ahead turns left at the limit, one ahead-left turns right. (The paper prints the table with c + 1 and c + 2
    entries, the trailing 0 being the sample at +pi, which is the one at -pi again; we keep one entry per sample.)
    """

    samples: int = 24
    threshold_m: float = 0.25
    v_mps: float = 0.22
    w_max_radps: float = 2.5
    #: the robot's body: with it, a sample's return is measured from the LiDAR's mount and the override drives
    #: when the body's gap to it is below ``threshold_m - inscribed radius`` (the paper's clearance for its round
    #: robot, z - r: the same test for a circle with the LiDAR at its centre, footprint-aware for a polygon)
    body: BodyConfig | None = None

    def __post_init__(self) -> None:
        if self.samples < 2 or self.samples % 2:
            raise PolicyError(f"obstacle override: samples (c) must be even and >= 2, got {self.samples}")
        if not self.threshold_m > 0 or not self.w_max_radps > 0:
            raise PolicyError("obstacle override: threshold_m and w_max_radps must be > 0")

    def omega_table(self) -> np.ndarray:
        """Eq. 11: the turn rate (rad/s) for an obstacle nearest at sample index i."""
        c = self.samples
        phi = self.w_max_radps / (c // 2)
        right = np.arange(c // 2) * phi  # 0, phi, ..., (c/2 - 1) phi
        left = -np.arange(c // 2 - 1, 0, -1) * phi  # -(c/2 - 1) phi, ..., -phi
        return np.concatenate([right, [self.w_max_radps], left])

    def sample_angles(self) -> np.ndarray:
        """The c sample directions (rad, robot frame), -pi first."""
        return -np.pi + np.arange(self.samples) * (2.0 * np.pi / self.samples)

    def command(self, scan: LaserScan) -> Twist | None:
        """The override command, or None when nothing is closer than the threshold (the policy drives)."""
        idx = nearest_beams(scan.angles, self.sample_angles())
        r = np.asarray(scan.ranges, dtype=np.float64)[idx]
        r = np.where(np.isnan(r), scan.range_min, r)  # a broken reading: an obstacle, as in PolicyNavigator
        r = np.where(np.isfinite(r) & (r >= scan.range_min), r, np.inf)
        limit = self.threshold_m
        if self.body is not None:
            a = np.asarray(scan.angles, dtype=np.float64)[idx]
            fin = np.isfinite(r)
            rr = np.where(fin, r, 0.0)
            pts = np.stack([scan.origin_x_m + rr * np.cos(a), scan.origin_y_m + rr * np.sin(a)], axis=-1)
            r = np.where(fin, self.body.distance_to(pts), np.inf)
            limit = self.threshold_m - self.body.inscribed_radius_m
        i = int(np.argmin(r))
        if not r[i] < limit:
            return None
        return Twist(self.v_mps, float(self.omega_table()[i]))
