"""Configuration of a simulated episode: the robot and its sensors (:mod:`hybridnav.robot`), the target object,
the task (reaching, time limit, spawning), the reward terms and the observation layout (frozen dataclasses, SI
units in the names). :class:`EnvConfig` holds them all; the Gymnasium envs (:mod:`hybridnav.envs`) and the batched
simulator (:mod:`hybridnav.sim.engine`) read it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from hybridnav.config import ConfigError, Range, merge
from hybridnav.robot import BodyConfig, CameraConfig, LidarConfig, RobotConfig


@dataclass(frozen=True)
class TargetConfig:
    """The target object standing at the goal: a red box, or a gold trophy (cup, stem, base)."""

    kind: Literal["box", "trophy"] = "box"
    #: box footprint (m) and height (m)
    box_size_m: tuple[float, float] = (0.2, 0.2)
    box_height_m: float = 0.3
    #: trophy scale factor on its built-in shape (cup r 0.1 m, total height 0.34 m)
    trophy_scale: float = 1.0


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms of the paper (section 3.1.3), each with a weight; the paper gives no numbers, these are ours.

    Per step: ``w_distance / (d + lambda_m)`` (Eq. 4), ``-w_angle * |wrap(theta_goal - theta_yaw)|`` (Eq. 5),
    ``w_action * (v - |w|)`` (Eq. 6, v in m/s, w in rad/s), ``-w_scan`` when the smallest LiDAR range is below
    ``scan_threshold_m`` (r_scan), ``w_progress * (d_prev - d)`` (not in the paper; 0 by default);
    at the end: ``+reach_bonus`` on reaching the target, ``-collision_penalty`` on a collision.
    """

    w_distance: float = 0.1
    lambda_m: float = 0.01
    w_angle: float = 0.1
    w_action: float = 0.1
    w_scan: float = 0.5
    scan_threshold_m: float = 0.25
    w_progress: float = 0.0
    reach_bonus: float = 200.0
    collision_penalty: float = 100.0

    def __post_init__(self) -> None:
        if self.lambda_m <= 0:
            raise ConfigError(f"reward.lambda_m must be > 0 (it keeps Eq. 4 finite), got {self.lambda_m}")


#: the paper's reward schemes: map 1 uses distance + angle + action; maps 2-3 add r_scan
REWARD_SCHEMES: dict[str, RewardConfig] = {
    "map1": RewardConfig(w_scan=0.0),
    "obstacles": RewardConfig(),
}


@dataclass(frozen=True)
class TaskConfig:
    """Episode rules: reaching, time limit, and how starts and targets are drawn."""

    #: the target is reached when the robot centre is within this distance of the target centre (m)
    reach_radius_m: float = 0.3
    #: episodes are truncated after this many control steps; None (the default, unless the map's ``env_defaults``
    #: set a number, as map1-3 do: 500): from each episode's shortest path, see :meth:`step_limit`
    max_steps: Annotated[int, Range(1, 10**8)] | None = None
    #: the time limit rule for ``max_steps: None``: ``path_time_factor`` x the time to drive the shortest path at
    #: top speed ...
    path_time_factor: float = 2.0
    #: ... plus this much for turning on the spot, looking around and recovering (s)
    extra_time_s: float = 30.0
    #: start-target distance bounds (m) for drawn episodes
    min_goal_distance_m: float = 1.0
    max_goal_distance_m: float = math.inf
    #: extra clearance (m) beyond the robot radius / target footprint at spawn
    spawn_margin_m: float = 0.05

    def __post_init__(self) -> None:
        if self.reach_radius_m <= 0 or (self.max_steps is not None and self.max_steps < 1):
            raise ConfigError("task.reach_radius_m must be > 0 and task.max_steps >= 1 (or null: from the path)")
        if not (self.path_time_factor >= 1.0 and self.extra_time_s >= 0.0):
            raise ConfigError("task.path_time_factor must be >= 1 and task.extra_time_s >= 0")
        if not 0 <= self.min_goal_distance_m < self.max_goal_distance_m:
            raise ConfigError("task needs 0 <= min_goal_distance_m < max_goal_distance_m")

    def step_limit(self, path_m: float, max_v_mps: float, dt_s: float) -> int:
        """The step limit of an episode whose shortest path is ``path_m`` (m): ``max_steps`` if set, else
        ``ceil((path_time_factor * path_m / max_v_mps + extra_time_s) / dt_s)``; a NaN path (no path found)
        counts as the extra time alone."""
        if self.max_steps is not None:
            return self.max_steps
        drive = self.path_time_factor * path_m / max_v_mps if math.isfinite(path_m) and max_v_mps > 0 else 0.0
        return max(1, math.ceil((drive + self.extra_time_s) / dt_s))


@dataclass(frozen=True)
class ObservationConfig:
    """Observation layout. Default: the paper's Eq. 3, ``[Target, scan_1 .. scan_k]``.

    ``Target`` is the centre column of the target in the camera image (Eq. 2) mapped to [-1, 1]
    (-1 = left image edge, +1 = right edge); when the target is not visible it is ``target_absent_value``
    (default 2.0, outside [-1, 1], so a policy can tell). Ranges are divided by the LiDAR's max range, so they
    lie in [0, 1], with no return (inf) read as 1. Options append: a 0/1 visibility ``target_flag``;
    ``goal`` = (distance / map diagonal, bearing / pi) in the robot frame; ``last_action`` = (v, w) / limits;
    ``memory`` = the five features of :class:`~hybridnav.policy.memory.TargetMemory` (where the target was last
    seen, carried along by odometry, how long ago, time in the episode), appended last.
    """

    target_absent_value: Annotated[float, Range(-1e6, 1e6)] = 2.0
    target_flag: bool = False
    goal: bool = False
    last_action: bool = False
    memory: bool = False


@dataclass(frozen=True)
class DelayConfig:
    """A real robot's latency, drawn anew for each episode (a training randomization): the policy sees an
    observation ``sense`` periods old, ``sense`` uniform in 0..``max_sense_steps`` (one period older still with
    ``jitter_prob``, a late scan), and its action reaches the wheels ``act`` periods later, ``act`` uniform in
    0..``max_act_steps`` (zero before the first one arrives). The same model as the evaluation's
    :class:`~hybridnav.conditions.Latency`, whose fixed values it spans. Off (all 0) by default."""

    max_sense_steps: Annotated[int, Range(0, 1000)] = 0
    max_act_steps: Annotated[int, Range(0, 1000)] = 0
    jitter_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.max_sense_steps < 0 or self.max_act_steps < 0 or not 0.0 <= self.jitter_prob <= 1.0:
            raise ConfigError("delay: max_sense_steps and max_act_steps must be >= 0 and jitter_prob in [0, 1]")

    @property
    def active(self) -> bool:
        return self.max_sense_steps > 0 or self.max_act_steps > 0 or self.jitter_prob > 0


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines a navigation environment; YAML and keyword overrides load into it."""

    map: str = "map2"
    #: control period (s)
    dt_s: float = 0.1
    #: the robot's body: footprint and limits
    robot: BodyConfig = field(default_factory=BodyConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    #: None: the map's reward scheme (``REWARD_SCHEMES``)
    reward: RewardConfig | None = None
    task: TaskConfig = field(default_factory=TaskConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    #: render camera frames every step (``info["frame"]``) and take Target from binarizing them, as the paper's
    #: simulation does; off, Target comes from the same per-column ray casts without drawing pixels
    frames: bool = False
    #: latency randomized per episode (what the env returns and applies; the simulation itself is not delayed)
    delay: DelayConfig = field(default_factory=DelayConfig)
    #: "map": obstacles move as the map says; "wander": every moving obstacle random-walks instead
    obstacle_motion: Literal["map", "wander"] = "map"

    def __post_init__(self) -> None:
        if not self.dt_s > 0:
            raise ConfigError(f"dt_s must be > 0, got {self.dt_s}")

    def robot_config(self) -> RobotConfig:
        """The robot of this env (body, LiDAR, camera, control period), as navigators are built from it."""
        return RobotConfig(body=self.robot, lidar=self.lidar, camera=self.camera, dt_s=self.dt_s)


def make_env_config(
    config: EnvConfig | Mapping[str, Any] | None = None,
    map_defaults: Mapping[str, Any] | None = None,
    **overrides: Any,
) -> EnvConfig:
    """An :class:`EnvConfig` from defaults, the map's suggested defaults, then ``config`` and ``overrides``.

    An explicit :class:`EnvConfig` is taken as it is (keyword overrides still apply).
    """
    if isinstance(config, EnvConfig):
        return merge(config, overrides)
    base = EnvConfig()
    user: dict[str, Any] = dict(config or {})
    user.update(overrides)
    if "map" in user:
        base = merge(base, {"map": user["map"]})
    if map_defaults:
        base = merge(base, map_defaults)
    return merge(base, user)


__all__ = [
    "BodyConfig",
    "CameraConfig",
    "EnvConfig",
    "LidarConfig",
    "ObservationConfig",
    "RewardConfig",
    "RobotConfig",
    "TargetConfig",
    "TaskConfig",
    "make_env_config",
]
