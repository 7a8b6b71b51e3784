"""The nodes' parameters: the navigator node's (:class:`NodeParams`), read once when a node starts, from ROS 1's
private parameters (``_name:=value``, :func:`ros1_params`) or ROS 2's parameters file and ``-p name:=value``
overrides (:func:`ros2_params`), each value checked against its field's type; :func:`param_help` lists a
parameter class's fields with their defaults and their ``#:`` comments, for ``--help``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar, TypeVar

from hybridnav.config import ConfigError, check_value, close_matches, read_yaml

P = TypeVar("P")


@dataclass(frozen=True)
class NodeParams:
    """The navigator node's parameters (``_name:=`` on ROS 1, ``-p name:=`` on ROS 2), read and checked once when
    the node starts."""

    #: navigator: hybrid, navigation, learned, sac, sac_bc, bc, dagger, ...
    method: str = "hybrid"
    #: map whose shipped policy and robot description (env_defaults) are used
    policy_map: str = "map2"
    #: a policy .npz, or a map name for its shipped policy (default: policy_map's)
    policy: str = ""
    #: target detector: threshold, onnx (shipped YOLO-v7-tiny), onnx:PATH
    detector: str = "threshold"
    #: built-in map or world file to plan on when there is no /map (default: /map)
    world: str = ""
    #: no map at all: plan on a blank map of the odom frame around the robot and each goal (given in that frame),
    #: the costmap built from the scans as the robot drives; /map and ~world are not used
    mapless: bool = False
    #: control rate (Hz)
    rate_hz: float = 10.0
    #: watchdog: zero /cmd_vel when the scan or pose is older than this (s, node and wall clock)
    timeout_s: float = 0.5
    #: the node stops (zero command, mode "reached") within this distance of the goal by its own pose estimate (m);
    #: below the simulator's 0.3 m success radius, so a few cm of localization error do not stop it just outside
    reach_m: float = 0.2
    #: sensor_msgs/LaserScan in
    scan_topic: str = "/scan"
    #: nav_msgs/Odometry in
    odom_topic: str = "/odom"
    #: sensor_msgs/Image in (rgb8, bgr8, rgba8, bgra8, mono8)
    image_topic: str = "/camera/image_raw"
    #: nav_msgs/OccupancyGrid in
    map_topic: str = "/map"
    #: geometry_msgs/PoseStamped in (map frame): the target
    goal_topic: str = "/move_base_simple/goal"
    #: geometry_msgs/Twist out
    cmd_topic: str = "/cmd_vel"
    #: std_msgs/String out: what the navigator is doing
    mode_topic: str = "~mode"
    #: nav_msgs/Path out: the global path
    path_topic: str = "~path"
    #: frame of /map and the goal
    map_frame: str = "map"
    #: std_msgs/String out, every stats_period_s: the node's figures as JSON (scan -> command latency since the
    #: last report: samples, median, p99, max ms; the step's median and max; ticks; the mode)
    stats_topic: str = "~stats"
    #: how often the figures go out on stats_topic (s); 0: never
    stats_period_s: float = 0.0
    #: write the scan-to-command latency figures (JSON) here on shutdown
    stats_file: str = ""
    #: seed of the navigator's randomness (localization particles)
    seed: int = 0
    #: also compute and publish a command as soon as each scan arrives (the timer then only fills gaps, e.g.
    #: the watchdog's zeros when the scan stops): latency = compute time instead of up to one timer period
    publish_on_scan: bool = False
    #: "external": the map -> odom transform comes from /tf (AMCL, a SLAM node); "builtin": this node localizes
    #: with hybridnav's AMCL on /scan, /odom and the map, and broadcasts map -> odom itself
    localization: str = "external"
    #: builtin localization: the initial pose in the map frame (m, rad), until one arrives on /initialpose
    initial_x: float = 0.0
    #: builtin localization: initial y in the map frame (m)
    initial_y: float = 0.0
    #: builtin localization: initial heading in the map frame (rad)
    initial_yaw: float = 0.0
    #: a scan must cover at least this field of view (deg); 0: 90 % of the robot's LiDAR (360 deg for the
    #: TurtleBot3): a scan of a few degrees cannot show the obstacles the navigator steers around
    min_scan_fov_deg: float = 0.0
    #: a scan with more ranges than this is implausible for a 2-D LiDAR and stops the robot
    max_scan_ranges: int = 20_000
    #: the robot: a profile name (turtlebot3_burger, limo) or a profile YAML file; "": the TurtleBot3 Burger with
    #: what ~policy_map's world says of it. Its LiDAR mount places the scans (the LaserScan's frame is taken to be
    #: the profile's LiDAR), its footprint is what the planners keep clear
    robot: str = ""
    #: drive a policy trained for another robot profile
    any_robot: bool = False

    #: the parameters that must be > 0 (a subclass adds its own)
    POSITIVE: ClassVar[tuple[str, ...]] = ("rate_hz", "timeout_s", "reach_m")

    def __post_init__(self) -> None:
        from hybridnav.config import ConfigError

        for name in self.POSITIVE:
            if not getattr(self, name) > 0:
                raise ConfigError(f"parameter ~{name} must be positive, got {getattr(self, name)}")
        if self.max_scan_ranges < 1 or not 0 <= self.min_scan_fov_deg <= 360:
            raise ConfigError("parameters: ~max_scan_ranges must be >= 1 and ~min_scan_fov_deg in [0, 360]")


@dataclass(frozen=True)
class MoveBaseParams(NodeParams):
    """The ROS 1 node's parameters: the navigator's, plus move_base's action ("" turns it off)."""

    #: the move_base_msgs/MoveBaseAction server's name
    action_name: str = "move_base"
    #: action feedback rate (Hz)
    feedback_hz: float = 5.0

    POSITIVE: ClassVar[tuple[str, ...]] = (*NodeParams.POSITIVE, "feedback_hz")


@dataclass(frozen=True)
class Nav2Params(NodeParams):
    """The ROS 2 node's parameters: the ROS 1 node's, plus Nav2's interfaces ("" turns one off)."""

    #: a goal is reached (the robot stops, the action succeeds) within this distance by the pose estimate (m):
    #: the paper's success radius, near Nav2's default xy_goal_tolerance (0.25 m). A hybridnav goal is a target
    #: object (the 0.2 m box keeps the robot's centre about 0.21 m away), so the ROS 1 node's 0.2 m would rarely
    #: be reached, and the action would not end
    reach_m: float = 0.3

    #: geometry_msgs/PoseStamped goals, as RViz2's "2D Goal Pose" tool publishes them (beside ``goal_topic``)
    goal_pose_topic: str = "/goal_pose"
    #: the NavigateToPose action server's name
    action_name: str = "/navigate_to_pose"
    #: nav_msgs/Path: the A* path the map-based half follows (also on ``~/path``)
    plan_topic: str = "/plan"
    #: nav_msgs/OccupancyGrid: the map half's costmap (static, obstacle and inflation layers), Nav2's 0..100 scale
    costmap_topic: str = "/global_costmap/costmap"
    #: action feedback rate (Hz)
    feedback_hz: float = 5.0
    #: costmap publication rate (Hz; Nav2's global costmap publishes at 1 Hz)
    costmap_hz: float = 1.0

    POSITIVE: ClassVar[tuple[str, ...]] = (*NodeParams.POSITIVE, "feedback_hz", "costmap_hz")


def checked_params(cls: type[P], values: Mapping[str, Any], prefix: str = "") -> P:
    """``cls`` (a frozen dataclass of plain defaults) from ``values``, each checked against its field's type; an
    unknown name is a ``ConfigError`` that names the close matches. ``prefix``: how the errors spell a name
    (``~`` on ROS 1)."""
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    kw: dict[str, Any] = {}
    for name, value in values.items():
        if name not in known:
            hint = close_matches(name, known)
            raise ConfigError(
                f"unknown parameter {prefix}{name!r}" + (f"; did you mean {hint[0]!r}?" if hint else "")
                + f" valid: {', '.join(known)}, use_sim_time"
            )  # fmt: skip
        default: Any = known[name].default  # every field has a plain default
        kw[name] = check_value(type(default), value, f"parameter {prefix}{name}")
    return cls(**kw)


def ros1_params(cls: type[P], rospy: Any) -> P:
    """``cls`` from the node's ROS 1 private parameters (``~name``; a missing one keeps its default)."""
    return checked_params(cls, {f.name: rospy.get_param("~" + f.name, f.default) for f in fields(cls)}, "~")  # type: ignore[arg-type]


def ros2_params(cls: type[P], params_file: str | None, overrides: list[str], node: str) -> tuple[P, bool]:
    """``cls`` from a ROS 2 parameters file (``NODE: {ros__parameters: {...}}`` or ``/**: ...``) and
    ``name:=value`` overrides (later ones win); and use_sim_time."""
    import yaml

    values: dict[str, Any] = {}
    if params_file:
        data = read_yaml(params_file, "ROS 2 parameters file")
        if not isinstance(data, dict):
            raise ConfigError(f"{params_file}: expected NODE: {{ros__parameters: {{...}}}}")
        for key in ("/**", node, "/" + node):
            section = data.get(key)
            if isinstance(section, dict):
                inner = section.get("ros__parameters")
                if not isinstance(inner, dict):
                    raise ConfigError(f"{params_file}: {key}: expected a ros__parameters mapping")
                values.update(inner)
    for item in overrides:
        name, sep, raw = item.partition(":=")
        if not sep or not name:
            raise ConfigError(f"-p {item!r}: expected name:=value")
        values[name] = yaml.safe_load(raw) if raw else ""
    sim_time = bool(values.pop("use_sim_time", False))
    return checked_params(cls, values), sim_time


def param_help(cls: type, ros: int) -> str:
    """``cls``'s parameters with their defaults and meanings (the fields' ``#:`` comments), as ROS ``ros`` (1 or 2)
    spells them on the command line, for ``--help``."""
    from hybridnav.config import field_docs

    docs = field_docs(cls)
    mark, how = ("_", "_name:=value") if ros == 1 else ("", "-p name:=value")
    lines = [f"parameters ({how}; defaults in brackets):"]
    lines += [f"  {mark}{f.name} [{f.default!r}]: {docs.get(f.name, '')}".rstrip(": ") for f in fields(cls)]
    if ros == 2:
        lines.append("  use_sim_time [False]: the node's clock is /clock")
    return "\n".join(lines)
