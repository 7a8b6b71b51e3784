"""The navigators BARN runs, each mapless (:mod:`hybridnav.navigation.mapless`): the goal, odometry and the LiDAR.

- ``movebase_dwa``: the challenge's baseline as its parameters give it (SOURCE.md: ``base_local_planner`` with DWA;
  the DWA's max 0.5 m/s, min 0.1 m/s and 1.57 rad/s, the recoveries keeping the Jackal's own limits; accelerations
  10 m/s^2 and 20 rad/s^2, a 2.0 s horizon, 6 x 20 samples, occdist 0.1, pdist 0.75, gdist 1.0, a 0.30 m
  inflation, obstacles marked to 2.5 m and cleared to 3.0 m, 20 Hz, the 0.42 x 0.33 m costmap footprint with 0.1 m
  of padding). ``base_local_planner`` scores path and goal distances in cells; this DWA in metres, so its biases are
  the scales divided by the 0.05 m cell.
- ``navigation``: the classical navigator tuned for the Jackal and this benchmark (up to 2 m/s).
- ``policy``: the learned BARN policy alone (:mod:`~hybridnav.experiments.barn.learned`; the shipped one, or
  ``--policy FILE``), on the wheel odometry.
- ``hybrid``: the paper's switch: the policy while the goal is in the LiDAR's line of sight, ``navigation``
  otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from hybridnav.config import ConfigError, unknown_name_message
from hybridnav.navigation.classical import ClassicalConfig, ClassicalNavigator
from hybridnav.planning.costmap import CostmapConfig
from hybridnav.planning.dwa import DWAConfig
from hybridnav.planning.localization import OdometryPose
from hybridnav.robot import RobotConfig
from hybridnav.world.maps import WorldMap

#: the costmap cell (m) both configurations plan on
CELL_M = 0.05


def _hull_body(robot: RobotConfig, footprint: tuple[tuple[float, float], ...] | None = None) -> RobotConfig:
    """``robot`` with its footprint as the navigator plans with it: ``footprint``, else the rectangle that holds
    the body (the Jackal's wheels and chassis make a notched outline; padding a notch would fold it)."""
    if footprint is None:
        pts = robot.body.polygon
        if len(pts) == 0:
            return robot
        x0, y0 = pts.min(0)
        x1, y1 = pts.max(0)
        footprint = ((float(x1), float(y0)), (float(x1), float(y1)), (float(x0), float(y1)), (float(x0), float(y0)))
    return replace(robot, body=replace(robot.body, footprint=footprint))


def _mapless_config(
    costmap: CostmapConfig, dwa: DWAConfig, footprint_padding_m: float, replan_period_s: float = 1.0,
    planner_limits: tuple[float, float, float] | None = None,
) -> ClassicalConfig:  # fmt: skip
    """What both BARN navigators share: stop within 0.5 m of the goal (the protocol's success radius is 1 m), a
    static world (no moving-obstacle tracker), recoveries that know the body."""
    return ClassicalConfig(
        costmap=costmap, dwa=dwa, footprint_padding_m=footprint_padding_m, replan_period_s=replan_period_s,
        planner_limits=planner_limits,
        goal_tolerance_m=0.5, xy_goal_tolerance_m=0.5, track_moving=False, body_aware_recoveries=True,
    )  # fmt: skip


def movebase_dwa(robot: RobotConfig, window: WorldMap, odometry: OdometryPose) -> ClassicalNavigator:
    """The challenge's move_base + DWA baseline (see the module docstring), on ``robot``'s control period, planning
    on the blank ``window`` (odom frame) from ``odometry``."""
    nav_robot = _hull_body(robot, ((0.21, -0.165), (0.21, 0.165), (-0.21, 0.165), (-0.21, -0.165)))
    cfg = _mapless_config(
        costmap=CostmapConfig(
            resolution_m=CELL_M, inflation_radius_m=0.30, cost_scaling_factor=10.0,
            obstacle_range_m=2.5, raytrace_range_m=3.0, track_unknown=False,
        ),
        dwa=DWAConfig(
            acc_lim_x_mps2=10.0, acc_lim_theta_radps2=20.0, vx_samples=6, vth_samples=20, sim_time_s=2.0,
            sim_step_s=0.1, path_distance_bias=0.75 / CELL_M, goal_distance_bias=1.0 / CELL_M, occdist_scale=0.1,
            forward_point_distance_m=0.0, backward_penalty=0.0, local_window_m=2.5,
        ),
        footprint_padding_m=0.1,
        planner_limits=(0.1, 0.5, 1.57),
    )  # fmt: skip
    return ClassicalNavigator(window, cfg, odometry, nav_robot)


def jackal_navigation(robot: RobotConfig, window: WorldMap, odometry: OdometryPose) -> ClassicalNavigator:
    """The classical navigator tuned for the Jackal on BARN: its own limits (up to 2 m/s), its body's outline
    with a little padding, a horizon and a local window for that speed."""
    cfg = _mapless_config(
        costmap=CostmapConfig(
            resolution_m=CELL_M, inflation_radius_m=0.6, cost_scaling_factor=6.0,
            obstacle_range_m=5.0, raytrace_range_m=6.0, track_unknown=False,
        ),
        dwa=DWAConfig(
            acc_lim_x_mps2=robot.body.acc_lim_v_mps2 or 20.0, acc_lim_theta_radps2=robot.body.acc_lim_w_radps2 or 25.0,
            vx_samples=12, vth_samples=31, sim_time_s=1.2, sim_step_s=0.025,
            path_distance_bias=32.0, goal_distance_bias=24.0, occdist_scale=0.01,
            forward_point_distance_m=0.325, backward_penalty=100.0, local_window_m=3.5, allow_standstill=False,
        ),
        footprint_padding_m=0.03,
        replan_period_s=0.5,
    )  # fmt: skip
    return ClassicalNavigator(window, cfg, odometry, _hull_body(robot))


#: the BARN methods by name
BARN_METHODS: dict[str, Callable[[RobotConfig, WorldMap, OdometryPose], ClassicalNavigator]] = {
    "movebase_dwa": movebase_dwa,
    "navigation": jackal_navigation,
}


#: the BARN methods that drive a learned policy
LEARNED_METHODS = ("policy", "hybrid")
#: every BARN method's name
METHOD_NAMES = (*BARN_METHODS, *LEARNED_METHODS)


def barn_method(method: str) -> str:
    """``method`` if it names a BARN method; else a :class:`ConfigError` naming the close ones."""
    if method not in METHOD_NAMES:
        raise ConfigError(unknown_name_message("BARN method", method, METHOD_NAMES))
    return method


def barn_navigator(
    method: str, robot: RobotConfig, window: WorldMap, odometry: OdometryPose, policy: Any = None
) -> Any:
    """The ``method`` navigator for ``robot`` (see the module docstring) on the blank map ``window``; the learned
    methods drive ``policy`` (a BARN :class:`~hybridnav.policy.NumpyPolicy`)."""
    from hybridnav.experiments.barn.learned import BarnHybrid, PolicyDriver

    barn_method(method)
    if method in BARN_METHODS:
        return BARN_METHODS[method](robot, window, odometry)
    if policy is None:
        raise ConfigError(f"BARN method {method!r} needs a policy")
    if method == "policy":
        return PolicyDriver(policy, robot, odometry, window)
    return BarnHybrid(jackal_navigation(robot, window, odometry), policy)
