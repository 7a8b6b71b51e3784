"""Pose sources: what a map-based navigator believes its pose is (map frame, m, rad).

The paper adds localization noise to the map-based methods; :class:`NoisyPose` is the default for evaluation:
per-step Gaussian noise (sigma 0.02 m, 0.02 rad) plus a bias that random-walks (0.01 m and 0.005 rad per
sqrt(s)) and saturates at 0.10 m and 0.05 rad, about what AMCL gives a TurtleBot3 in a mapped room.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hybridnav.geometry import wrap_angle
from hybridnav.types import LaserScan, Pose2D, Twist
from hybridnav.world.maps import WorldMap


class PoseSource(Protocol):
    """Turns the measured pose (ground truth in simulation) into the navigator's estimate, each control period of
    ``dt`` s; ``scan`` is that period's LiDAR scan (robot frame), which a localizer such as AMCL reads."""

    def reset(self, pose: Pose2D, rng: np.random.Generator) -> None: ...

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float, scan: LaserScan | None = None) -> Pose2D: ...


class GroundTruthPose:
    """The measured pose as is (also what a robot's own localization gives the navigator)."""

    def reset(self, pose: Pose2D, rng: np.random.Generator) -> None:
        return None

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float, scan: LaserScan | None = None) -> Pose2D:
        return pose


@dataclass
class NoisyPose:
    """Ground truth + a slowly drifting, bounded bias + per-step Gaussian noise."""

    sigma_xy_m: float = 0.02
    sigma_theta_rad: float = 0.02
    bias_walk_xy_m: float = 0.01  # per sqrt(s)
    bias_walk_theta_rad: float = 0.005  # per sqrt(s)
    bias_max_xy_m: float = 0.10
    bias_max_theta_rad: float = 0.05

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(0)
        self._bias = np.zeros(3)

    def reset(self, pose: Pose2D, rng: np.random.Generator) -> None:
        self._rng = rng
        self._bias = np.zeros(3)

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float, scan: LaserScan | None = None) -> Pose2D:
        r = self._rng
        sq = math.sqrt(max(dt, 0.0))
        self._bias[:2] += r.normal(0.0, self.bias_walk_xy_m * sq, 2)
        self._bias[2] += r.normal(0.0, self.bias_walk_theta_rad * sq)
        n = math.hypot(self._bias[0], self._bias[1])
        if n > self.bias_max_xy_m:
            self._bias[:2] *= self.bias_max_xy_m / n
        self._bias[2] = min(max(self._bias[2], -self.bias_max_theta_rad), self.bias_max_theta_rad)
        nx, ny = r.normal(0.0, self.sigma_xy_m, 2)
        nt = r.normal(0.0, self.sigma_theta_rad)
        th = pose.theta + self._bias[2] + nt
        return Pose2D(pose.x + self._bias[0] + nx, pose.y + self._bias[1] + ny, wrap_angle(th))

    @property
    def bias(self) -> np.ndarray:
        return self._bias.copy()


@dataclass
class OdometryPose:
    """Wheel-odometry dead reckoning from the known start: integrates the measured velocity with multiplicative
    slip noise (fractional std of v and w per step), so the error grows without bound."""

    slip_v: float = 0.05
    slip_w: float = 0.05

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(0)
        self._est = np.zeros(3)

    def reset(self, pose: Pose2D, rng: np.random.Generator) -> None:
        self._rng = rng
        self._est = pose.as_array()

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float, scan: LaserScan | None = None) -> Pose2D:
        v = velocity.v * (1.0 + self._rng.normal(0.0, self.slip_v))
        w = velocity.w * (1.0 + self._rng.normal(0.0, self.slip_w))
        x, y, th = self._est
        th_mid = th + 0.5 * w * dt
        self._est = np.array(
            [
                x + v * dt * math.cos(th_mid),
                y + v * dt * math.sin(th_mid),
                wrap_angle(th + w * dt),
            ]
        )
        return Pose2D.from_array(self._est)


POSE_SOURCES = ("ground_truth", "noisy", "odometry", "amcl")


def make_pose_source(name: str, world: WorldMap | None = None) -> PoseSource:
    """A pose source by name: ground_truth, noisy (the evaluation default), odometry, amcl (a particle filter on
    the scan against ``world``'s map, :mod:`hybridnav.planning.amcl`)."""
    from hybridnav.config import ConfigError, unknown_name_message

    if name not in POSE_SOURCES:
        raise ConfigError(unknown_name_message("pose source", name, POSE_SOURCES))
    if name == "amcl":
        if world is None:
            raise ConfigError("pose source 'amcl' needs the map it localizes on")
        from hybridnav.planning.amcl import AmclPose

        return AmclPose(world)
    src: PoseSource = {"ground_truth": GroundTruthPose, "noisy": NoisyPose, "odometry": OdometryPose}[name]()
    return src


def pose_source_params(name: str) -> dict[str, object]:
    """The named pose source's parameters, for result files."""
    if name == "amcl":
        from dataclasses import asdict

        from hybridnav.planning.amcl import AmclConfig

        return {"name": name, **asdict(AmclConfig())}
    src = make_pose_source(name)
    return {"name": name, **{k: v for k, v in vars(src).items() if not k.startswith("_")}}
