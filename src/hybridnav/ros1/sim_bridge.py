"""``hybridnav ros sim --map MAP``: the simulator as a ROS 1 robot (what stage_ros is to Stage).

Subscribes ``/cmd_vel`` (geometry_msgs/Twist; zero after ``~cmd_timeout_s`` without one, as a base controller
does). Publishes every step: ``/scan`` (sensor_msgs/LaserScan, frame ``base_scan``), ``/odom`` (nav_msgs/Odometry,
``odom`` -> ``base_footprint``: the simulator's exact pose, or its drifting odometry with ``--odometry-slip``),
``/tf`` (``map`` -> ``odom``, the exact localization: identity unless the odometry drifts; ``odom`` ->
``base_footprint``; ``base_footprint`` -> ``base_scan``), ``/camera/image_raw`` (sensor_msgs/Image rgb8) and
``~status`` (std_msgs/String, JSON: time, pose, goal, distance, success, collision, done); once, latched: ``/map``
(nav_msgs/OccupancyGrid of the static world) and, with ``~publish_goal``, the episode's target as
``/move_base_simple/goal``.

Time: with ``~sim_clock`` (default) the bridge publishes ``/clock`` and sets ``/use_sim_time``, stepping
``~speed`` times faster than real time (1.0: real time); without it, it steps on the wall clock.
"""

from __future__ import annotations

import contextlib
import json
from typing import Any

import numpy as np

from hybridnav.geometry import quaternion_from_yaw


def run_sim(
    map_name: str,
    seed: int = 0,
    speed: float = 1.0,
    sim_clock: bool = True,
    argv: list[str] | None = None,
    view: Any = None,
    robot: str | None = None,
    beams: int = 360,
    cmd_timeout_s: float = 0.5,
    exit_when_done: bool = False,
    odometry_slip: float = 0.0,
    lidar_noise_m: float = 0.0,
) -> int:
    """Run the bridge until ROS shuts down or, with ``exit_when_done``, the episode ends. ``beams``,
    ``cmd_timeout_s`` and ``exit_when_done`` (the command line's) are the defaults of the private parameters of the
    same names (``_beams:=``, ...); ``~publish_goal`` (True) latches the target on /move_base_simple/goal."""
    from hybridnav.ros1 import import_rospy

    rospy = import_rospy()
    import geometry_msgs.msg as gm
    import nav_msgs.msg as nm
    import rosgraph_msgs.msg as rgm
    import sensor_msgs.msg as sm
    import std_msgs.msg as stdm
    import tf2_msgs.msg as tfm

    from hybridnav.node.sim_session import RobotState, SimSession, run_paced

    if sim_clock:
        rospy.set_param("/use_sim_time", True)
    from hybridnav.ros1 import require_master

    require_master()
    rospy.init_node("hybridnav_sim", argv=argv, disable_signals=False)
    if sim_clock:

        def forget_sim_time() -> None:  # nodes started after the simulator has gone use the wall clock again
            with contextlib.suppress(Exception):  # the master may be gone already
                rospy.delete_param("/use_sim_time")

        rospy.on_shutdown(forget_sim_time)
    beams = int(rospy.get_param("~beams", beams))
    cmd_timeout = float(rospy.get_param("~cmd_timeout_s", cmd_timeout_s))
    publish_goal = bool(rospy.get_param("~publish_goal", True))
    exit_when_done = bool(rospy.get_param("~exit_when_done", exit_when_done))
    session = SimSession(map_name, seed, beams=beams, cmd_timeout_s=cmd_timeout, speed=speed, robot=robot,
                         odometry_slip=odometry_slip, lidar_noise_m=lidar_noise_m)  # fmt: skip
    lc = session.lidar

    clock_pub = rospy.Publisher("/clock", rgm.Clock, queue_size=1) if sim_clock else None
    scan_pub = rospy.Publisher("/scan", sm.LaserScan, queue_size=1)
    odom_pub = rospy.Publisher("/odom", nm.Odometry, queue_size=1)
    tf_pub = rospy.Publisher("/tf", tfm.TFMessage, queue_size=10)
    img_pub = rospy.Publisher("/camera/image_raw", sm.Image, queue_size=1)
    status_pub = rospy.Publisher("~status", stdm.String, queue_size=10, latch=True)
    map_pub = rospy.Publisher("/map", nm.OccupancyGrid, queue_size=1, latch=True)
    goal_pub = rospy.Publisher("/move_base_simple/goal", gm.PoseStamped, queue_size=1, latch=True)

    def stamp() -> Any:
        return rospy.Time.from_sec(session.t) if sim_clock else rospy.Time.now()

    rospy.Subscriber("/cmd_vel", gm.Twist, lambda m: session.command(float(m.linear.x), float(m.angular.z)))

    def publish_clock() -> None:
        if clock_pub is not None:
            c = rgm.Clock()
            c.clock = rospy.Time.from_sec(session.t)
            clock_pub.publish(c)

    # the static map, as a map server would serve it, and the latched goal
    publish_clock()
    map_pub.publish(_grid_msg(nm, session, stamp()))
    goal = session.goal
    if publish_goal:
        goal_pub.publish(_goal_msg(gm, goal, stamp()))

    def publish_state(s: RobotState) -> None:
        publish_clock()
        st = stamp()
        frames = (("map", "odom", *s.map_to_odom()), ("odom", "base_footprint", *s.odom),
                  ("base_footprint", "base_scan", lc.mount_x_m, lc.mount_y_m, 0.0))  # fmt: skip
        scan_pub.publish(_scan_msg(sm, session, s.ranges, st))
        odom_pub.publish(_odom_msg(nm, s, st))
        tf_pub.publish(tfm.TFMessage(transforms=[_tf_msg(gm, *f, st) for f in frames]))
        if s.frame is not None:
            img_pub.publish(_image_msg(sm, s.frame, st))
        status_pub.publish(stdm.String(data=json.dumps(s.status)))

    rospy.loginfo(f"hybridnav sim: {map_name} seed {seed}, target at ({goal[0]:.2f}, {goal[1]:.2f}), dt {session.dt} s")
    run_paced(session, publish_state, lambda: not rospy.is_shutdown(), exit_when_done, view)
    return 0


# ---------------------------------------------------------------------------------------------- ROS 1 messages


def _grid_msg(nm: Any, session: Any, stamp: Any) -> Any:
    """The static world as a nav_msgs/OccupancyGrid in the map frame."""
    res, h, w, origin, data = session.grid_fields()
    grid = nm.OccupancyGrid()
    grid.header.frame_id, grid.header.stamp = "map", stamp
    grid.info.resolution = res
    grid.info.height, grid.info.width = h, w
    grid.info.origin.position.x, grid.info.origin.position.y = origin
    grid.info.origin.orientation.w = 1.0
    grid.data = data
    return grid


def _goal_msg(gm: Any, goal: tuple[float, float], stamp: Any) -> Any:
    """The episode's target as a geometry_msgs/PoseStamped in the map frame."""
    g = gm.PoseStamped()
    g.header.frame_id, g.header.stamp = "map", stamp
    g.pose.position.x, g.pose.position.y = goal
    g.pose.orientation.w = 1.0
    return g


def _tf_msg(gm: Any, parent: str, child: str, x: float, y: float, yaw: float, stamp: Any) -> Any:
    """A geometry_msgs/TransformStamped ``parent`` -> ``child`` (m, rad)."""
    t = gm.TransformStamped()
    t.header.frame_id, t.child_frame_id = parent, child
    t.header.stamp = stamp
    t.transform.translation.x, t.transform.translation.y = x, y
    qx, qy, qz, qw = quaternion_from_yaw(yaw)
    t.transform.rotation.x, t.transform.rotation.y = qx, qy
    t.transform.rotation.z, t.transform.rotation.w = qz, qw
    return t


def _scan_msg(sm: Any, session: Any, ranges: Any, stamp: Any) -> Any:
    """A sensor_msgs/LaserScan in the ``base_scan`` frame, with the session's beam angles and range limits."""
    ang, lc = session.angles, session.lidar
    scan = sm.LaserScan()
    scan.header.frame_id, scan.header.stamp = "base_scan", stamp
    scan.angle_min = float(ang[0])
    scan.angle_increment = float(ang[1] - ang[0]) if len(ang) > 1 else 0.0
    scan.angle_max = float(ang[-1])
    scan.range_min, scan.range_max = float(lc.min_range_m), float(lc.max_range_m)
    scan.scan_time = scan.time_increment = 0.0
    scan.ranges = ranges
    return scan


def _odom_msg(nm: Any, s: Any, stamp: Any) -> Any:
    """The odometry pose and the velocity as nav_msgs/Odometry, ``odom`` -> ``base_footprint``."""
    odom = nm.Odometry()
    odom.header.frame_id, odom.header.stamp, odom.child_frame_id = "odom", stamp, "base_footprint"
    odom.pose.pose.position.x, odom.pose.pose.position.y = s.odom[0], s.odom[1]
    o = odom.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(s.odom[2])
    odom.twist.twist.linear.x, odom.twist.twist.angular.z = s.v, s.w
    return odom


def _image_msg(sm: Any, frame: np.ndarray, stamp: Any) -> Any:
    """A camera frame (H, W, 3) uint8 as an rgb8 sensor_msgs/Image."""
    img = sm.Image()
    img.header.frame_id, img.header.stamp = "camera", stamp
    img.height, img.width = int(frame.shape[0]), int(frame.shape[1])
    img.encoding, img.is_bigendian, img.step = "rgb8", 0, int(frame.shape[1]) * 3
    img.data = np.ascontiguousarray(frame).tobytes()
    return img
