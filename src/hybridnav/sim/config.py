"""Configuration of the simulated robot and its sensors (frozen dataclasses, SI units in the names)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from hybridnav.config import ConfigError


@dataclass(frozen=True)
class RobotConfig:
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
class TargetConfig:
    """The target object standing at the goal: a red box, or a gold trophy (cup, stem, base)."""

    kind: Literal["box", "trophy"] = "box"
    #: box footprint (m) and height (m)
    box_size_m: tuple[float, float] = (0.2, 0.2)
    box_height_m: float = 0.3
    #: trophy scale factor on its built-in shape (cup r 0.1 m, total height 0.34 m)
    trophy_scale: float = 1.0
