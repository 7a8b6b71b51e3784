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

from hybridnav.types import Pose2D, Twist


class PoseSource(Protocol):
    """Turns the measured pose (ground truth in simulation) into the navigator's estimate."""

    def reset(self, pose: Pose2D, rng: np.random.Generator) -> None: ...

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float) -> Pose2D: ...


class GroundTruthPose:
    """The measured pose as is (also what a robot's own localization gives the navigator)."""

    def reset(self, pose: Pose2D, rng: np.random.Generator) -> None:
        return None

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float) -> Pose2D:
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

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float) -> Pose2D:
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
        return Pose2D(pose.x + self._bias[0] + nx, pose.y + self._bias[1] + ny, math.atan2(math.sin(th), math.cos(th)))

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

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float) -> Pose2D:
        v = velocity.v * (1.0 + self._rng.normal(0.0, self.slip_v))
        w = velocity.w * (1.0 + self._rng.normal(0.0, self.slip_w))
        x, y, th = self._est
        th_mid = th + 0.5 * w * dt
        self._est = np.array(
            [
                x + v * dt * math.cos(th_mid),
                y + v * dt * math.sin(th_mid),
                math.atan2(math.sin(th + w * dt), math.cos(th + w * dt)),
            ]
        )
        return Pose2D.from_array(self._est)


POSE_SOURCES = {"ground_truth": GroundTruthPose, "noisy": NoisyPose, "odometry": OdometryPose}


def make_pose_source(name: str) -> PoseSource:
    """A pose source by name: ground_truth, noisy (the evaluation default), odometry."""
    from hybridnav.config import ConfigError, unknown_name_message

    if name not in POSE_SOURCES:
        raise ConfigError(unknown_name_message("pose source", name, POSE_SOURCES))
    src: PoseSource = POSE_SOURCES[name]()
    return src
