"""The robot a navigator drives: its body (footprint, velocity limits), its sensors and its control period.

:class:`RobotConfig` is what every navigator is built from (:mod:`hybridnav.navigation.factory`), in the simulator
and on a robot alike; the simulator's :class:`~hybridnav.sim.config.EnvConfig` holds the same parts and gives its
robot with :meth:`~hybridnav.sim.config.EnvConfig.robot_config`. Defaults: a TurtleBot3 Burger (the paper's
robot) with its LDS-01 LiDAR and a 60-degree camera.

Frames and units: the robot frame has x forward, y left, angles counter-clockwise from x (rad); lengths in m,
velocities in m/s and rad/s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from hybridnav.config import ConfigError, from_mapping
from hybridnav.types import Twist


@dataclass(frozen=True)
class BodyConfig:
    """Differential-drive robot with a circular footprint (TurtleBot3 Burger defaults)."""

    radius_m: float = 0.105
    min_v_mps: float = -0.22
    max_v_mps: float = 0.22
    max_w_radps: float = 2.5
    #: acceleration limits; 0 means unlimited (the command is applied at once)
    acc_lim_v_mps2: float = 0.0
    acc_lim_w_radps2: float = 0.0

    def __post_init__(self) -> None:
        if self.radius_m <= 0:
            raise ConfigError(f"robot.radius_m must be > 0, got {self.radius_m}")
        if not self.min_v_mps <= self.max_v_mps:
            raise ConfigError(f"robot.min_v_mps ({self.min_v_mps}) must be <= max_v_mps ({self.max_v_mps})")
        if self.max_w_radps <= 0:
            raise ConfigError(f"robot.max_w_radps must be > 0, got {self.max_w_radps}")
        if self.acc_lim_v_mps2 < 0 or self.acc_lim_w_radps2 < 0:
            raise ConfigError("robot acceleration limits must be >= 0 (0 = unlimited)")

    @property
    def limits(self) -> tuple[float, float, float]:
        """(min_v m/s, max_v m/s, max_w rad/s), the arguments of :meth:`Twist.clamped`."""
        return (self.min_v_mps, self.max_v_mps, self.max_w_radps)

    def clamp(self, cmd: Twist) -> Twist:
        """``cmd`` within the limits (NaN becomes 0)."""
        return cmd.clamped(self.min_v_mps, self.max_v_mps, self.max_w_radps)

    def to_action(self, cmd: Twist) -> np.ndarray:
        """The normalized action in [-1, 1]^2 (float32) that the simulator scales back to ``cmd`` (inverse of
        the paper's Eq. 1), after clamping ``cmd`` to the limits."""
        c = self.clamp(cmd)
        lo, hi = self.min_v_mps, self.max_v_mps
        a_v = float(np.clip(2.0 * (c.v - lo) / (hi - lo) - 1.0, -1.0, 1.0)) if hi > lo else 0.0
        return np.array([a_v, c.w / self.max_w_radps], dtype=np.float32)

    def from_action(self, action: np.ndarray) -> Twist:
        """Eq. 1: a normalized action in [-1, 1]^2 scaled to the limits (m/s, rad/s)."""
        a0 = float(np.clip(action[0], -1.0, 1.0))
        a1 = float(np.clip(action[1], -1.0, 1.0))
        lo, hi = self.min_v_mps, self.max_v_mps
        return Twist(lo + (a0 + 1.0) * 0.5 * (hi - lo), a1 * self.max_w_radps)


@dataclass(frozen=True)
class LidarConfig:
    """2D LiDAR at the robot centre (LDS-01 defaults: 0.12-3.5 m).

    Beam angles, in the robot frame (counter-clockwise from the heading): a full circle (fov 360 deg) has
    beam i at 2*pi*i/beams, beam 0 straight ahead, as the LDS-01's LaserScan; a partial field of view spans
    -fov/2 .. +fov/2 with both ends included.
    Readings below ``min_range_m``, beyond ``max_range_m``, and random dropouts read as ``no_return``:
    ``"inf"`` (ROS LaserScan convention) or ``"zero"`` (what many drivers, the LDS-01's included, send).
    """

    beams: int = 24
    fov_deg: float = 360.0
    min_range_m: float = 0.12
    max_range_m: float = 3.5
    noise_std_m: float = 0.0
    dropout_prob: float = 0.0
    no_return: Literal["inf", "zero"] = "inf"
    height_m: float = 0.17

    def __post_init__(self) -> None:
        if self.beams < 1:
            raise ConfigError(f"lidar.beams must be >= 1, got {self.beams}")
        if not 0 < self.fov_deg <= 360:
            raise ConfigError(f"lidar.fov_deg must be in (0, 360], got {self.fov_deg}")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ConfigError("lidar ranges need 0 <= min_range_m < max_range_m")
        if self.noise_std_m < 0 or not 0 <= self.dropout_prob <= 1:
            raise ConfigError("lidar.noise_std_m must be >= 0 and dropout_prob in [0, 1]")


@dataclass(frozen=True)
class CameraConfig:
    """Forward pinhole camera at the robot centre, optical axis along the heading, level."""

    width: int = 160
    height: int = 120
    hfov_deg: float = 60.0
    height_m: float = 0.12
    #: height of walls and obstacles as drawn (m); all are taller than the camera
    wall_height_m: float = 0.5

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ConfigError(f"camera resolution must be at least 8x8, got {self.width}x{self.height}")
        if not 1 <= self.hfov_deg < 179:
            raise ConfigError(f"camera.hfov_deg must be in [1, 179), got {self.hfov_deg}")
        if not 0 < self.height_m < self.wall_height_m:
            raise ConfigError("camera.height_m must be in (0, wall_height_m)")


@dataclass(frozen=True)
class RobotConfig:
    """The whole robot as a navigator sees it: body, LiDAR, camera and the control period.

    ``from_mapping(RobotConfig, {...})`` and :meth:`from_env_defaults` build it from YAML-style mappings (the keys
    of :class:`~hybridnav.sim.config.EnvConfig`: ``robot`` = the body, ``lidar``, ``camera``, ``dt_s``)."""

    body: BodyConfig = field(default_factory=BodyConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    #: control period (s): one command per period
    dt_s: float = 0.1

    def __post_init__(self) -> None:
        if not self.dt_s > 0:
            raise ConfigError(f"dt_s must be > 0, got {self.dt_s}")

    @property
    def radius_m(self) -> float:
        """Footprint radius (m)."""
        return self.body.radius_m

    @property
    def limits(self) -> tuple[float, float, float]:
        """(min_v m/s, max_v m/s, max_w rad/s)."""
        return self.body.limits

    @property
    def hfov_rad(self) -> float:
        """The camera's horizontal field of view (rad)."""
        return float(np.radians(self.camera.hfov_deg))

    @staticmethod
    def from_env_defaults(defaults: Mapping[str, Any] | None, beams: int | None = None) -> RobotConfig:
        """The robot a map's ``env_defaults`` describe (its ``robot``, ``lidar``, ``camera``, ``dt_s``; other keys
        are the simulator's and ignored here), with the LiDAR's beam count set to ``beams`` if given."""
        d = dict(defaults or {})
        data: dict[str, Any] = {
            "body": d.get("robot", {}),
            "lidar": dict(d.get("lidar", {})),
            "camera": d.get("camera", {}),
        }
        if "dt_s" in d:
            data["dt_s"] = d["dt_s"]
        if beams is not None:
            data["lidar"]["beams"] = beams
        return from_mapping(RobotConfig, data)


#: the paper's robot: TurtleBot3 Burger (r 0.105 m, 0.22 m/s, 2.5 rad/s), LDS-01 LiDAR, 10 Hz control
TURTLEBOT3_BURGER = RobotConfig()
