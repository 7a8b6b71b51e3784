"""``hybridnav ros sim --map MAP``: the simulator as a ROS 1 robot (what stage_ros is to Stage).

Subscribes ``/cmd_vel`` (geometry_msgs/Twist; zero after ``~cmd_timeout_s`` without one, as a base controller does) and
``~teleport`` (geometry_msgs/PoseStamped, map frame: the robot is put there at rest before the next step, as a kidnapper
would; a pose in an obstacle is refused with a warning). Publishes every step: ``/scan`` (sensor_msgs/LaserScan, frame
``base_scan``), ``/odom`` (nav_msgs/Odometry, ``odom`` -> ``base_footprint``: the simulator's exact pose, or its
drifting odometry with ``--odometry-slip``), ``/tf`` (``map`` -> ``odom``, the exact localization: identity unless the
odometry drifts; ``odom`` -> ``base_footprint``; ``base_footprint`` -> ``base_scan``), ``/camera/image_raw``
(sensor_msgs/Image rgb8) and ``~status`` (std_msgs/String, JSON: time, pose, goal, distance, success, collision, done);
once, latched: ``/map`` (nav_msgs/OccupancyGrid of the static world) and, with ``~publish_goal``, the episode's target
as ``/move_base_simple/goal``.

Time: with ``~sim_clock`` (default) the bridge publishes ``/clock`` and sets ``/use_sim_time``, stepping
``~speed`` times faster than real time (1.0: real time); without it, it steps on the wall clock.
"""

from __future__ import annotations

import contextlib
import json
from typing import Any

from hybridnav.ros1.messages import goal_msg, grid_msg, image_msg, odom_msg, scan_msg, transform_stamped


def _start_node(rospy: Any, argv: list[str] | None, sim_clock: bool) -> None:
    """The simulator's node on the running master; with ``sim_clock`` the ROS graph's clock is /clock while it
    runs (and the wall clock again for nodes started after it has gone)."""
    from hybridnav.ros1 import require_master

    if sim_clock:
        rospy.set_param("/use_sim_time", True)
    require_master()
    rospy.init_node("hybridnav_sim", argv=argv, disable_signals=False)
    if sim_clock:

        def forget_sim_time() -> None:
            with contextlib.suppress(Exception):  # the master may be gone already
                rospy.delete_param("/use_sim_time")

        rospy.on_shutdown(forget_sim_time)


def _publishers(rospy: Any, sim_clock: bool) -> dict[str, Any]:
    """The bridge's publishers by topic (no /clock on the wall clock)."""
    import geometry_msgs.msg as gm
    import nav_msgs.msg as nm
    import rosgraph_msgs.msg as rgm
    import sensor_msgs.msg as sm
    import std_msgs.msg as stdm
    import tf2_msgs.msg as tfm

    topics = (
        ("/clock", rgm.Clock, 1, False), ("/scan", sm.LaserScan, 1, False), ("/odom", nm.Odometry, 1, False),
        ("/tf", tfm.TFMessage, 10, False), ("/camera/image_raw", sm.Image, 1, False),
        ("~status", stdm.String, 10, True), ("/map", nm.OccupancyGrid, 1, True),
        ("/move_base_simple/goal", gm.PoseStamped, 1, True),
    )  # fmt: skip
    return {
        topic: rospy.Publisher(topic, cls, queue_size=q, latch=latch)
        for topic, cls, q, latch in topics
        if sim_clock or topic != "/clock"
    }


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
    continuous: bool = False,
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

    _start_node(rospy, argv, sim_clock)
    beams = int(rospy.get_param("~beams", beams))
    cmd_timeout = float(rospy.get_param("~cmd_timeout_s", cmd_timeout_s))
    publish_goal = bool(rospy.get_param("~publish_goal", True))
    exit_when_done = bool(rospy.get_param("~exit_when_done", exit_when_done))
    session = SimSession(map_name, seed, beams=beams, cmd_timeout_s=cmd_timeout, speed=speed, robot=robot,
                         odometry_slip=odometry_slip, lidar_noise_m=lidar_noise_m, continuous=continuous)  # fmt: skip
    lc = session.lidar

    pub = _publishers(rospy, sim_clock)

    def stamp() -> Any:
        return rospy.Time.from_sec(session.t) if sim_clock else rospy.Time.now()

    rospy.Subscriber("/cmd_vel", gm.Twist, lambda m: session.command(float(m.linear.x), float(m.angular.z)))
    rospy.Subscriber("~teleport", gm.PoseStamped, session.teleport_from_msg)

    def publish_clock() -> None:
        if "/clock" in pub:
            c = rgm.Clock()
            c.clock = rospy.Time.from_sec(session.t)
            pub["/clock"].publish(c)

    # the static map, as a map server would serve it, and the latched goal
    publish_clock()
    pub["/map"].publish(grid_msg(nm, session, stamp()))
    goal = session.goal
    if publish_goal:
        pub["/move_base_simple/goal"].publish(goal_msg(gm, goal, stamp()))

    def publish_state(s: RobotState) -> None:
        publish_clock()
        st = stamp()
        frames = (("map", "odom", *s.map_to_odom()), ("odom", "base_footprint", *s.odom),
                  ("base_footprint", "base_scan", lc.mount_x_m, lc.mount_y_m, 0.0))  # fmt: skip
        pub["/scan"].publish(scan_msg(sm, session, s.ranges, st))
        pub["/odom"].publish(odom_msg(nm, s, st))
        pub["/tf"].publish(tfm.TFMessage(transforms=[transform_stamped(gm, *f, st) for f in frames]))
        if s.frame is not None:
            pub["/camera/image_raw"].publish(image_msg(sm, s.frame, st))
        pub["~status"].publish(stdm.String(data=json.dumps(s.status)))

    rospy.loginfo(f"hybridnav sim: {map_name} seed {seed}, target at ({goal[0]:.2f}, {goal[1]:.2f}), dt {session.dt} s")
    run_paced(session, publish_state, lambda: not rospy.is_shutdown(), exit_when_done, view)
    return 0
