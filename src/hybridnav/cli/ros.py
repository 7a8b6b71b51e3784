"""ROS 1 and ROS 2: the navigator and the SLAM node, the simulator as a robot, bags."""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import (
    Command,
    JsonOut,
    LiveView,
    OneMap,
    RobotFlag,
    Seeded,
    flag_needs,
    frozen,
    live_view,
    needing,
)
from hybridnav.config import ConfigError, Positive, Range
from hybridnav.extras import need
from hybridnav.io import atomic_write_text


@frozen
class RosArgs:
    #: ROS remappings and private parameters (name:=value, _param:=value), from the command line's rest
    ros_args: tuple[str, ...] = arg((), cli=False)


@frozen
class RosNavigateCmd(RosArgs):
    """The navigator as a ROS 1 node: /scan, /odom, /tf, camera, /map and the goal in; /cmd_vel out."""


@frozen
class SimFlags(Seeded, OneMap, RobotFlag, LiveView):
    #: times real time (the sim clock only)
    speed: Annotated[float, Range(0.01, 100.0)] = 1.0
    #: no /clock: step and stamp on the wall clock
    wall_clock: bool = False
    #: LiDAR beams
    beams: Annotated[int, Range(1, 10_000)] = 360
    #: zero velocity after this long without /cmd_vel (s)
    cmd_timeout_s: Annotated[float, Range(0.0, 60.0, lo_open=True)] = 0.5
    #: exit when the episode ends
    exit_when_done: bool = False
    #: /odom drifts: the velocity integrated with this fractional std on v and w per step (0: the exact pose);
    #: map -> odom on /tf keeps the exact localization
    odometry_slip: Annotated[float, Range(0.0, 1.0)] = 0.0
    #: Gaussian noise on every LiDAR range (m)
    lidar_noise: Annotated[float, Range(0.0, 1.0)] = 0.0
    #: the robot lives on (a soak): reaching the target or the step limit does not end the run, touching an
    #: obstacle puts it back where it was a step before (a bumper stop; counted as bumps in the status)
    continuous: bool = False


@frozen
class RosSimCmd(SimFlags, RosArgs):
    """The simulator as a ROS 1 robot (/cmd_vel in; /scan, /odom, /tf, ... out)."""


@frozen
class RosRecordCmd:
    """Record a session's topics to a ROS 1 bag."""

    #: the bag to write
    out: str = "session.bag"
    #: the topics (default: scan, odom, cmd_vel, goal, mode, path)
    topics: tuple[str, ...] | None = None
    #: seconds (0: until Ctrl-C)
    duration: Annotated[float, Range(0.0, 10**7)] = 0.0


@frozen
class RosConvertCmd:
    """Convert a bag: ROS 1 .bag <-> ROS 2 rosbag2 folder (rosbags)."""

    #: a ROS 1 .bag or a rosbag2 folder
    src: str = arg(positional=True)
    #: the bag to write (a .bag for ROS 1, a folder for ROS 2)
    dst: str = arg(positional=True)
    #: ROS 2 storage
    storage: Literal["mcap", "sqlite3"] = "mcap"


@frozen
class RosMetricsCmd(JsonOut):
    """Evaluate-style figures of a recorded session (ROS 1 or ROS 2 bag)."""

    #: the bag
    bag: str = arg(positional=True)
    #: success radius around the goal (m)
    reach: Positive = 0.3


@frozen
class Ros2NavigateCmd:
    """The navigator as a ROS 2 node (the ROS 1 node's parameters, without the '_')."""

    #: ROS 2 parameters YAML (NODE: {ros__parameters: {...}})
    params_file: str | None = None
    #: a parameter
    param: tuple[str, ...] = arg((), short="-p", append=True, metavar="NAME:=VALUE")


@frozen
class Ros2GotoCmd:
    """Send a nav2_msgs/action/NavigateToPose goal, print its feedback, exit with its result (0: succeeded; 1:
    aborted, canceled or rejected; 2: no server; Ctrl-C cancels the goal)."""

    #: goal x in the map frame (m)
    x: Annotated[float, Range(-1e6, 1e6)] = arg(positional=True, metavar="X")
    #: goal y in the map frame (m)
    y: Annotated[float, Range(-1e6, 1e6)] = arg(positional=True, metavar="Y")
    #: goal heading in the map frame (rad; hybridnav drives to the position)
    yaw: Annotated[float, Range(-10.0, 10.0)] = arg(0.0, positional=True, metavar="YAW")
    #: the goal's frame
    frame: str = "map"
    #: the action server
    action: str = "/navigate_to_pose"
    #: give up (and cancel the goal) after this long (s; 0: never)
    timeout_s: Annotated[float, Range(0.0, 1e6)] = 0.0


@frozen
class RosSlamCmd(RosArgs):
    """Live mapping as a ROS 1 node: /scan and /odom (or /tf) in; /map and map -> odom on /tf out; the map and
    graph written to --out DIR (or _out:=DIR) every _save_every_s and on shutdown."""

    #: the folder the map and graph are written to (the parameter out)
    out: str | None = None


@frozen
class Ros2SlamCmd(Ros2NavigateCmd):
    """Live mapping as a ROS 2 node: /scan and /odom (or /tf) in; /map (transient local) and map -> odom on /tf
    out; the map and graph written to --out DIR (or -p out:=DIR) every save_every_s and on shutdown."""

    #: the folder the map and graph are written to (the parameter out)
    out: str | None = None


@frozen
class Ros2SimCmd(SimFlags):
    """The simulator as a ROS 2 robot (/cmd_vel in; /scan, /odom, /tf, ... out)."""

    #: do not latch the target on /goal_pose and /move_base_simple/goal (a mission client sends the goals)
    no_goal: bool = False
    #: the LiDAR's rate (Hz of simulated time; the simulation steps once per scan; 0: the map's, 10 Hz)
    scan_hz: Annotated[float, Range(0.0, 200.0)] = 0.0
    #: the camera's rate (Hz of simulated time; 0: one frame per step)
    camera_hz: Annotated[float, Range(0.0, 200.0)] = 0.0
    #: the camera frames' size, WIDTHxHEIGHT (scaled from the rendered frame; default: as rendered)
    camera_size: str | None = None


@frozen
class Ros2RecordCmd(RosRecordCmd):
    """Record ROS 2 topics to a rosbag2 bag (MCAP; sqlite3 for Humble)."""

    #: the bag folder to create
    out: str = arg(metavar="FOLDER")
    #: the storage
    storage: Literal["mcap", "sqlite3"] = "mcap"


def run_ros_navigate(spec: RosNavigateCmd) -> int:
    """The ROS 1 node (a missing ROS is a RosUnavailableError: main's one-line error)."""
    from hybridnav.ros1.rospy_node import run_node

    return run_node(["hybridnav", *spec.ros_args])


def run_ros_sim(spec: RosSimCmd) -> int:
    from hybridnav.ros1.sim_bridge import run_sim
    from hybridnav.world.registry import load_map

    with live_view(spec, load_map(spec.map), spec.robot) as view:
        return run_sim(
            spec.map,
            seed=spec.seed,
            speed=spec.speed,
            sim_clock=not spec.wall_clock,
            argv=["hybridnav", *spec.ros_args],
            view=view,
            robot=spec.robot,
            beams=spec.beams,
            cmd_timeout_s=spec.cmd_timeout_s,
            exit_when_done=spec.exit_when_done,
            odometry_slip=spec.odometry_slip,
            lidar_noise_m=spec.lidar_noise,
            continuous=spec.continuous,
        )


def run_ros_record(spec: RosRecordCmd) -> int:
    from hybridnav.ros1.record import DEFAULT_TOPICS, record

    n = record(spec.out, spec.topics or DEFAULT_TOPICS, spec.duration)
    print(f"wrote {n} messages to {spec.out}")
    return 0


def run_ros_convert(spec: RosConvertCmd) -> int:
    from hybridnav.ros1.record import convert_bag

    convert_bag(spec.src, spec.dst, spec.storage)
    print(f"wrote {spec.dst}")
    return 0


def run_ros_metrics(spec: RosMetricsCmd) -> int:
    from hybridnav.ros1.record import metrics

    m = metrics(spec.bag, spec.reach)
    print(json.dumps(m, indent=1))
    if spec.json:
        atomic_write_text(spec.json, json.dumps(m, indent=1))
    return 0


def run_ros2_goto(spec: Ros2GotoCmd) -> int:
    from hybridnav.ros2.goto import run_goto

    return run_goto(spec.x, spec.y, spec.yaw, frame=spec.frame, action=spec.action, timeout_s=spec.timeout_s)


def run_ros2_navigate(spec: Ros2NavigateCmd) -> int:
    from hybridnav.ros2.navigate import parse_params, run_node2

    params, sim_time = parse_params(spec.params_file, list(spec.param))
    return run_node2(params, sim_time)


def run_ros2_slam(spec: Ros2SlamCmd) -> int:
    from hybridnav.node.slam import SlamNodeParams
    from hybridnav.ros2.navigate import parse_params
    from hybridnav.ros2.slam import NODE_NAME, run_slam2
    from hybridnav.slam.graph import import_gtsam

    import_gtsam()
    given = list(spec.param) + ([f"out:={spec.out}"] if spec.out else [])
    params, _ = parse_params(spec.params_file, given, NODE_NAME, SlamNodeParams)
    return run_slam2(params)


def run_ros_slam(spec: RosSlamCmd) -> int:
    from hybridnav.ros1.rospy_node import run_slam_node
    from hybridnav.slam.graph import import_gtsam

    import_gtsam()
    return run_slam_node(["hybridnav", *spec.ros_args, *([f"_out:={spec.out}"] if spec.out else [])])


def run_ros2_record(spec: Ros2RecordCmd) -> int:
    from hybridnav.ros2.record import record2

    n = record2(spec.out, spec.topics, spec.duration, spec.storage)
    print(f"wrote {n} messages to {spec.out} ({spec.storage})")
    return 0


def run_ros2_sim(spec: Ros2SimCmd) -> int:
    from hybridnav.ros2.sim import SensorRates, run_sim2
    from hybridnav.world.registry import load_map

    with live_view(spec, load_map(spec.map), spec.robot) as view:
        return run_sim2(
            spec.map,
            seed=spec.seed,
            speed=spec.speed,
            wall_clock=spec.wall_clock,
            beams=spec.beams,
            cmd_timeout_s=spec.cmd_timeout_s,
            exit_when_done=spec.exit_when_done,
            odometry_slip=spec.odometry_slip,
            lidar_noise_m=spec.lidar_noise,
            view=view,
            robot=spec.robot,
            continuous=spec.continuous,
            publish_goal=not spec.no_goal,
            sensors=SensorRates(spec.scan_hz, spec.camera_hz, _size(spec.camera_size)),
        )


def _size(text: str | None) -> tuple[int, int] | None:
    """ "640x480" -> (640, 480)."""
    if text is None:
        return None
    w, sep, h = text.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and 0 < int(w) <= 8192 and 0 < int(h) <= 8192):
        raise ConfigError(f"--camera-size {text!r}: give WIDTHxHEIGHT in pixels, e.g. 640x480")
    return int(w), int(h)


#: ``hybridnav ros WHAT``
ROS1: dict[str, Command[Any]] = {
    "navigate": Command(RosNavigateCmd, run_ros_navigate, epilog=lambda: _params_help("navigate", 1)),
    "slam": Command(RosSlamCmd, run_ros_slam, needing(need("slam", "gtsam")), lambda: _params_help("slam", 1)),
    "sim": Command(RosSimCmd, run_ros_sim, flag_needs, lambda: _ROS_SIM_EPILOG),
    "record": Command(RosRecordCmd, run_ros_record),
    "convert": Command(RosConvertCmd, run_ros_convert, needing(need("ros2", "rosbags"))),
    "metrics": Command(RosMetricsCmd, run_ros_metrics, needing(need("ros2", "rosbags"))),
}
#: ``hybridnav ros2 WHAT``
_DDS = need("ros2", "cyclonedds")
ROS2: dict[str, Command[Any]] = {
    "navigate": Command(Ros2NavigateCmd, run_ros2_navigate, needing(_DDS), lambda: _params_help("navigate", 2)),
    "goto": Command(Ros2GotoCmd, run_ros2_goto, needing(_DDS)),
    "slam": Command(Ros2SlamCmd, run_ros2_slam, needing(_DDS, need("slam", "gtsam")), lambda: _params_help("slam", 2)),
    "sim": Command(Ros2SimCmd, run_ros2_sim, lambda spec: [_DDS, *flag_needs(spec)]),
    "record": Command(Ros2RecordCmd, run_ros2_record, needing(need("ros2"))),
}


_ROS_SIM_EPILOG = "ROS parameters of the same names (_beams:=360, ...) override the flags; _publish_goal [True]"


def _params_help(node: str, ros: int) -> str:
    """The parameters of the navigator or the SLAM node, as the ROS version spells them."""
    from hybridnav.node.params import MoveBaseParams, Nav2Params, NodeParams, param_help

    if node == "slam":
        from hybridnav.node.slam import SlamNodeParams

        cls: type[NodeParams] | type[SlamNodeParams] = SlamNodeParams
    else:
        cls = Nav2Params if ros == 2 else MoveBaseParams
    return param_help(cls, ros)
