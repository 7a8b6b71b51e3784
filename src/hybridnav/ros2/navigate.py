"""``hybridnav ros2 navigate``: the navigator as a ROS 2 node, over DDS (no rclpy), with the ROS 1 node's core.

The same logic as ``hybridnav ros navigate`` (:class:`hybridnav.ros.node.NavigatorCore`: the navigator, the
watchdog on the node's and the wall clock, the scan checks, the goal radius) on ROS 2 topics: ``/scan``
(sensor_msgs/LaserScan, sensor-data QoS), ``/odom`` (nav_msgs/Odometry), ``/tf`` (``map -> odom``), the camera
(sensor-data QoS), ``/map`` and the goal (transient local, as a map server and a latched goal publish them) in;
``/cmd_vel`` (geometry_msgs/Twist, reliable), ``~/mode`` (std_msgs/String) and ``~/path`` (nav_msgs/Path) out.

Parameters: the ROS 1 node's (:class:`~hybridnav.ros.node.NodeParams`, without the leading ``~``), plus
``use_sim_time`` (the node's clock is ``/clock``), from ``--params-file FILE`` (ROS 2's layout:
``NODE: {ros__parameters: {...}}`` or ``/**: ...``) and ``-p name:=value`` (later ones win).
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from dataclasses import fields
from typing import Any

from hybridnav.config import ConfigError, check_value, close_matches, read_yaml
from hybridnav.ros import convert
from hybridnav.ros.node import NavigatorCore, NodeParams
from hybridnav.types import Pose2D, Twist

log = logging.getLogger(__name__)

NODE_NAME = "hybridnav_navigator"


def parse_params(params_file: str | None, overrides: list[str], node: str = NODE_NAME) -> tuple[NodeParams, bool]:
    """The node's parameters from a ROS 2 parameters file and ``name:=value`` overrides; and use_sim_time."""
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
    known = {f.name: f for f in fields(NodeParams)}
    kw: dict[str, Any] = {}
    for name, value in values.items():
        if name not in known:
            hint = close_matches(name, known)
            raise ConfigError(
                f"unknown parameter {name!r}" + (f"; did you mean {hint[0]!r}?" if hint else "") + f" valid: "
                f"{', '.join(known)}, use_sim_time"
            )
        default: Any = known[name].default
        kw[name] = check_value(type(default), value, f"parameter {name}")
    return NodeParams(**kw), sim_time


def _ros2_names(p: NodeParams) -> dict[str, str]:
    """ROS 1's private names (``~mode``) as ROS 2's (``~/mode``)."""
    return {
        k: ("~/" + v[1:].lstrip("/") if v.startswith("~") else v)
        for k, v in (("mode", p.mode_topic), ("path", p.path_topic))
    }


def run_node2(params: NodeParams, sim_time: bool = False, stop: threading.Event | None = None) -> int:
    """Run the node until SIGINT / SIGTERM (or ``stop``); publishes a zero Twist on the way out."""
    from hybridnav.ros2 import msgs
    from hybridnav.ros2.transport import LATCHED, SENSOR, Ros2Node
    from hybridnav.world.maps import grid_world

    core = NavigatorCore(params)
    node = Ros2Node(NODE_NAME)
    names = _ros2_names(params)
    stop = stop or threading.Event()
    cmd_pub = node.publisher(params.cmd_topic, msgs.Twist)
    mode_pub = node.publisher(names["mode"], msgs.String, LATCHED)
    path_pub = node.publisher(names["path"], msgs.Path, LATCHED)
    clock = [0.0]
    lock = threading.Lock()
    last: dict[str, Any] = {"mode": "", "path": None, "pub": -1e9}

    def now() -> float:
        return clock[0] if sim_time else time.time()

    def publish(cmd: Twist) -> None:
        cmd_pub(msgs.Twist(linear=msgs.Vector3(x=float(cmd.v)), angular=msgs.Vector3(z=float(cmd.w))))

    def tick() -> None:
        with lock:
            last["pub"] = time.monotonic()
            try:
                cmd = core.step(now(), time.perf_counter())
            except Exception as e:  # never leave the robot moving on an exception
                log.error("hybridnav: navigator failed (%s); stopping", e)
                cmd, core.mode = Twist(0.0, 0.0), "error"
            publish(cmd)
            core.note_published(time.perf_counter())
            if core.mode != last["mode"]:
                mode_pub(msgs.String(data=core.mode))
                last["mode"] = core.mode
            path = core.global_path()
            if path is not None and path is not last["path"]:
                header = msgs.Header(stamp=msgs.stamp(now()), frame_id=params.map_frame)
                poses = [
                    msgs.PoseStamped(header=header, pose=msgs.Pose(position=msgs.Point(x=float(x), y=float(y))))
                    for x, y in path
                ]
                path_pub(msgs.Path(header=header, poses=poses))
                last["path"] = path

    def on_scan(m: Any) -> None:
        arrived = time.perf_counter()
        try:
            core.on_scan(convert.scan_from_msg(m), now(), arrived)
        except convert.MessageError as e:
            core.reject_scan(str(e))
            if params.publish_on_scan:
                tick()
            raise
        if params.publish_on_scan:
            tick()

    def on_odom(m: Any) -> None:
        core.on_odom(convert.pose_from_msg(m.pose.pose), convert.twist_from_odom(m), now(), time.perf_counter())

    def on_tf(m: Any) -> None:
        for t in m.transforms:
            if t.header.frame_id.lstrip("/") == params.map_frame and t.child_frame_id.lstrip("/") == "odom":
                q = t.transform.rotation
                tr = t.transform.translation
                core.on_map_to_odom(Pose2D(float(tr.x), float(tr.y), convert.yaw_from_quaternion(q)))

    def on_goal(m: Any) -> None:
        before = core.goal
        core.on_goal(float(m.pose.position.x), float(m.pose.position.y))
        if core.goal != before:
            log.info("hybridnav: goal (%.2f, %.2f)", m.pose.position.x, m.pose.position.y)

    def on_clock(m: Any) -> None:
        clock[0] = msgs.seconds(m.clock)

    node.subscribe(params.scan_topic, msgs.LaserScan, on_scan, SENSOR)
    node.subscribe(params.odom_topic, msgs.Odometry, on_odom)
    node.subscribe("/tf", msgs.TFMessage, on_tf)
    node.subscribe(params.image_topic, msgs.Image, lambda m: core.on_image(convert.image_from_msg(m), now()), SENSOR)
    node.subscribe(
        params.map_topic,
        msgs.OccupancyGrid,
        lambda m: core.on_map(grid_world(convert.grid_from_msg(m), "ros_map")),
        LATCHED,
    )
    node.subscribe(params.goal_topic, msgs.PoseStamped, on_goal, LATCHED)
    if sim_time:
        node.subscribe("/clock", msgs.Clock, on_clock, SENSOR)

    def shutdown(signum: int, frame: Any) -> None:
        stop.set()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, shutdown)
        signal.signal(signal.SIGTERM, shutdown)
    log.info("hybridnav: %s navigator up on ROS 2 (DDS); waiting for a goal on %s", params.method, params.goal_topic)
    period = 1.0 / params.rate_hz
    next_t = time.monotonic()
    while not stop.is_set():
        next_t += period
        if not (params.publish_on_scan and time.monotonic() - last["pub"] < 0.9 * period):
            tick()
        delay = next_t - time.monotonic()
        if delay > 0:
            stop.wait(delay)
        else:
            next_t = time.monotonic()
    for _ in range(3):
        publish(Twist(0.0, 0.0))
        time.sleep(0.02)
    summary = core.latency_summary()
    log.info("hybridnav: scan-to-cmd_vel latency %s", json.dumps(summary))
    if params.stats_file:
        from hybridnav.io import atomic_write_text

        atomic_write_text(params.stats_file, json.dumps({"latency": summary, "mode": core.mode}))
    node.close()
    return 0
