"""``hybridnav ros2 sim --map MAP``: the simulator as a ROS 2 robot over DDS (the ROS 1 bridge's topics and frames).

Subscribes ``/cmd_vel`` (geometry_msgs/Twist; zero after ``cmd_timeout_s`` without one). Publishes every step
``/scan`` (sensor data QoS, frame ``base_scan``), ``/odom`` (``odom`` -> ``base_footprint``: the exact pose, or
drifting odometry with ``odometry_slip``), ``/tf`` (``map`` -> ``odom``, the exact localization, ``odom`` ->
``base_footprint``, ``base_footprint`` -> ``base_scan``), ``/camera/image_raw``
(rgb8, sensor data QoS), ``/clock`` (unless ``wall_clock``) and ``/hybridnav_sim/status`` (std_msgs/String JSON);
transient local: ``/map`` and the target as ``/goal_pose`` and ``/move_base_simple/goal``. ``/hybridnav_sim/teleport``
(geometry_msgs/PoseStamped) kidnaps the robot.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.geometry import quaternion_from_yaw
from hybridnav.node.sim_session import RobotState, SimSession, run_paced

log = logging.getLogger(__name__)

#: geometry_msgs/PoseStamped (map frame): the robot is put there at rest before the next step, as a kidnapper
#: would (the odometry does not see it); a pose in an obstacle is refused with a warning
TELEPORT_TOPIC = "/hybridnav_sim/teleport"


def _scan(M: Any, st: Any, angles: np.ndarray, lidar: Any, ranges: Any) -> Any:
    """The sensor_msgs/LaserScan of one scan (``angles``: the beams', rad; ``lidar``: its range limits, m)."""
    return M.LaserScan(
        header=M.Header(stamp=st, frame_id="base_scan"),
        angle_min=float(angles[0]),
        angle_max=float(angles[-1]),
        angle_increment=float(angles[1] - angles[0]) if len(angles) > 1 else 0.0,
        range_min=float(lidar.min_range_m),
        range_max=float(lidar.max_range_m),
        ranges=ranges,
    )


def _odometry(M: Any, st: Any, s: RobotState) -> Any:
    """The nav_msgs/Odometry of the robot's odometry pose and measured velocity."""
    ox, oy, oth = s.odom
    qx, qy, qz, qw = quaternion_from_yaw(oth)
    pose = M.Pose(position=M.Point(x=ox, y=oy), orientation=M.Quaternion(x=qx, y=qy, z=qz, w=qw))
    twist = M.Twist(linear=M.Vector3(x=s.v), angular=M.Vector3(z=s.w))
    return M.Odometry(
        header=M.Header(stamp=st, frame_id="odom"),
        child_frame_id="base_footprint",
        pose=M.PoseWithCovariance(pose=pose),
        twist=M.TwistWithCovariance(twist=twist),
    )


def _image(M: Any, st: Any, frame: np.ndarray) -> Any:
    """The sensor_msgs/Image (rgb8) of a camera frame (H, W, 3)."""
    f = np.ascontiguousarray(frame)
    return M.Image(
        header=M.Header(stamp=st, frame_id="camera"),
        height=int(f.shape[0]),
        width=int(f.shape[1]),
        encoding="rgb8",
        step=int(f.shape[1]) * 3,
        data=f.tobytes(),
    )


def _inputs(node: Any, session: SimSession) -> None:
    """``/cmd_vel`` drives the robot; a pose on :data:`TELEPORT_TOPIC` kidnaps it (a malformed one is refused)."""
    from hybridnav.ros2 import msgs as M

    node.subscribe("/cmd_vel", M.Twist, lambda m: session.command(float(m.linear.x), float(m.angular.z)))
    node.subscribe(TELEPORT_TOPIC, M.PoseStamped, session.teleport_from_msg)


def _publish_map_and_target(node: Any, session: SimSession, stamp: Any, goal: bool) -> None:
    """The static map, as a map server serves it, and (with ``goal``) the target as a latched goal on both goal
    topics."""
    from hybridnav.ros2 import msgs as M
    from hybridnav.ros2.transport import LATCHED

    res, h, w, origin, data = session.grid_fields()
    info = M.MapMetaData(map_load_time=stamp(), resolution=res, width=w, height=h,
                         origin=M.Pose(position=M.Point(x=origin[0], y=origin[1])))  # fmt: skip
    node.publisher("/map", M.OccupancyGrid, LATCHED)(
        M.OccupancyGrid(header=M.Header(stamp=stamp(), frame_id="map"), info=info, data=data)
    )
    gx, gy = session.goal
    for topic in ("/move_base_simple/goal", "/goal_pose") if goal else ():
        node.publisher(topic, M.PoseStamped, LATCHED)(
            M.PoseStamped(header=M.Header(stamp=stamp(), frame_id="map"), pose=M.Pose(position=M.Point(x=gx, y=gy)))
        )


@dataclass(frozen=True)
class SensorRates:
    """The simulated sensors' rates and the camera's size, for a load test: a 40 Hz LiDAR steps the simulation
    every 25 ms (one scan per step); the camera publishes at ``camera_hz`` of simulated time (0: every step), its
    frames scaled (nearest pixel) to ``camera_size`` (width, height; None: as rendered)."""

    scan_hz: float = 0.0
    camera_hz: float = 0.0
    camera_size: tuple[int, int] | None = None


def resized(frame: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    """``frame`` (H, W, 3) scaled to ``size`` (width, height) by the nearest pixel."""
    if size is None or (frame.shape[1], frame.shape[0]) == size:
        return frame
    w, h = size
    rows = np.arange(h) * frame.shape[0] // h
    cols = np.arange(w) * frame.shape[1] // w
    out: np.ndarray = frame.take(rows, axis=0).take(cols, axis=1)  # two 1-D takes: 4x faster than one 2-D
    return out


def run_sim2(
    map_name: str,
    seed: int = 0,
    speed: float = 1.0,
    wall_clock: bool = False,
    beams: int = 360,
    cmd_timeout_s: float = 0.5,
    exit_when_done: bool = False,
    stop: threading.Event | None = None,
    view: Any = None,
    robot: str | None = None,
    odometry_slip: float = 0.0,
    lidar_noise_m: float = 0.0,
    continuous: bool = False,
    publish_goal: bool = True,
    sensors: SensorRates | None = None,
) -> int:
    from hybridnav.procs import stop_on_signals
    from hybridnav.ros2 import msgs as M
    from hybridnav.ros2.transport import LATCHED, SENSOR, Ros2Node

    sensors = sensors or SensorRates()
    session = SimSession(map_name, seed, beams=beams, cmd_timeout_s=cmd_timeout_s, speed=speed, robot=robot,
                         odometry_slip=odometry_slip, lidar_noise_m=lidar_noise_m, continuous=continuous,
                         dt_s=1.0 / sensors.scan_hz if sensors.scan_hz > 0 else None)  # fmt: skip
    camera_due = [0.0]
    node = Ros2Node("hybridnav_sim")
    stop = stop or threading.Event()
    pubs = {
        "scan": node.publisher("/scan", M.LaserScan, SENSOR),
        "odom": node.publisher("/odom", M.Odometry),
        "tf": node.publisher("/tf", M.TFMessage),
        "image": node.publisher("/camera/image_raw", M.Image, SENSOR),
        "status": node.publisher("/hybridnav_sim/status", M.String, LATCHED),
        "clock": node.publisher("/clock", M.Clock, SENSOR),
    }

    def stamp() -> M.Time:
        return M.stamp(session.t if not wall_clock else time.time())

    _inputs(node, session)
    _publish_map_and_target(node, session, stamp, publish_goal)
    ang = session.angles
    lc = session.lidar

    def publish(s: RobotState) -> None:
        st = stamp()
        if not wall_clock:
            pubs["clock"](M.Clock(clock=st))
        pubs["scan"](_scan(M, st, ang, lc, s.ranges))
        pubs["odom"](_odometry(M, st, s))
        ox, oy, oth = s.odom
        pubs["tf"](
            M.TFMessage(
                transforms=[
                    M.transform_stamped("map", "odom", *s.map_to_odom(), st),
                    M.transform_stamped("odom", "base_footprint", ox, oy, oth, st),
                    M.transform_stamped("base_footprint", "base_scan", lc.mount_x_m, lc.mount_y_m, 0.0, st),
                ]
            )
        )
        if s.frame is not None and session.t + 1e-9 >= camera_due[0]:
            pubs["image"](_image(M, st, resized(s.frame, sensors.camera_size)))
            if sensors.camera_hz > 0:
                camera_due[0] = max(camera_due[0] + 1.0 / sensors.camera_hz, session.t)
        pubs["status"](M.String(data=json.dumps(s.status)))

    stop_on_signals(stop)
    log.info("hybridnav sim (ROS 2): %s seed %d, target at (%.2f, %.2f), dt %s s", map_name, seed, *session.goal,
             session.dt)  # fmt: skip
    run_paced(session, publish, lambda: not stop.is_set(), exit_when_done, view)
    node.close()
    return 0
