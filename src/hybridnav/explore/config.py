"""What an exploration is given (:class:`ExploreConfig`) and what it gives back (:class:`ExploreResult`, with its
pictures)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hybridnav.config import ConfigError


@dataclass(frozen=True)
class ExploreConfig:
    """The explorer's settings; times are simulated seconds."""

    #: the time limit (simulated minutes)
    minutes: float = 30.0
    #: the map is rendered and the frontier chosen again at this period (s)
    refresh_s: float = 2.0
    #: frontier clusters smaller than this many cells are noise (a gap between two rays)
    min_frontier_cells: int = 5
    #: a frontier the robot reached, or gave up on, is not chosen again within this radius (m)
    blacklist_radius_m: float = 0.5
    #: give up on a frontier the robot has not come 0.1 m closer to for this long (s)
    goal_timeout_s: float = 30.0
    #: the LiDAR's Gaussian range noise (m) and the odometry's slip (fractional std of v and w per step)
    lidar_noise_m: float = 0.01
    odometry_slip: float = 0.05
    #: SLAM has lost track after this many consecutive keyframes matched to nothing (their scan's match response
    #: below ``SlamConfig.min_match_response`` around where the odometry put them; in exploring the built-in
    #: worlds no keyframe was, so one is a kidnapped robot or a broken odometry)
    lost_keyframes: int = 1
    #: lost, the robot stops, turns on the spot and searches its whole map for where it is (global localization,
    #: slam/relocalize.py) every ``relocalize_every_s``, and goes on from there; it ends the exploration (with the
    #: map made before) only when that fails for ``lost_timeout_s``. Off: losing track ends it at once
    relocalize: bool = True
    relocalize_every_s: float = 1.0
    lost_timeout_s: float = 60.0
    #: a weak match of a scan with fewer returns than this is not lost track: the odometry carries the pose (an
    #: open hall, a few returns of a far shelf), and the weak match is counted
    lost_min_points: int = 60
    #: end when no keyframe could be made (the LiDAR sees nothing within range) for this long (s); only where rays
    #: without a return map nothing (``missing_ray_fraction`` 0): otherwise they map free space, and the open
    #: hall has frontiers to drive to
    blind_s: float = 20.0
    #: never drive backwards (Nav2's TurtleBot3 settings: min_vel_x 0): a LiDAR's blind zone behind the body
    #: (the LDS-01's 0.12 m) and the space the robot has not seen are where a reverse would go
    never_reverse: bool = True
    #: drive back to the start once no reachable frontier is left
    return_home: bool = True
    #: the live map recasts at most this many keyframes that a loop closure moved per refresh (the farthest moved
    #: first; the others at the next refreshes)
    max_recast: int = 200
    #: a frame of the GIF and a point of the mapped-share curve every (s)
    frame_every_s: float = 5.0
    #: teleport the robot to a random free place at this time (s; the kidnapped-robot fault; None: never)
    kidnap_at_s: float | None = None
    #: a ray that returns nothing marks free space to this fraction of the LiDAR's range (Cartographer's
    #: missing-data rays; 0: off, only returns map anything)
    missing_ray_fraction: float = 0.9
    #: leave the episode's target object standing while exploring (off: the building is mapped before the object
    #: is put in it, so a map used across episodes holds no object where one episode's target happened to stand)
    with_target: bool = False
    #: keep the world's moving obstacles moving while exploring (off: the building is mapped empty, as one maps
    #: a building before the people come in; on, they leave occupied traces and shadows in a map that is kept)
    with_moving_obstacles: bool = False

    def __post_init__(self) -> None:
        for name in ("minutes", "refresh_s", "goal_timeout_s", "blind_s", "frame_every_s", "relocalize_every_s",
                     "lost_timeout_s"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"explore: {name} must be a finite number > 0, got {v}")
        if not 0.0 <= self.missing_ray_fraction <= 1.0:
            raise ConfigError(f"explore: missing_ray_fraction must be in [0, 1], got {self.missing_ray_fraction}")
        if self.min_frontier_cells < 1 or self.lost_keyframes < 1 or self.max_recast < 1:
            raise ConfigError("explore: min_frontier_cells, lost_keyframes and max_recast must be >= 1")


@dataclass
class Frame:
    """One picture of the exploration: the live map's classes (0 free, 1 occupied, 2 unknown), its origin (m), the
    estimated trajectory so far, the frontier cells (map frame, m) and the goal."""

    classes: np.ndarray
    origin: tuple[float, float]
    trajectory: np.ndarray
    frontier_xy: np.ndarray
    goal: tuple[float, float] | None
    t: float


@dataclass
class ExploreResult:
    """What :func:`explore` did; ``record`` is ``explore.json``."""

    record: dict[str, Any]
    slam: Any
    drive: Any
    truth: np.ndarray
    start: np.ndarray
    frames: list[Frame] = field(default_factory=list)
