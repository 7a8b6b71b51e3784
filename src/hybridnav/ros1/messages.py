"""ROS 1 messages from hybridnav values (rospy's message classes are handed in, so this module imports no ROS): the
map, the goal, a planar transform, the scan, the odometry, the camera image."""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridnav.geometry import quaternion_from_yaw


def grid_msg(nm: Any, session: Any, stamp: Any) -> Any:
    """The static world as a nav_msgs/OccupancyGrid in the map frame."""
    res, h, w, origin, data = session.grid_fields()
    grid = nm.OccupancyGrid()
    grid.header.frame_id, grid.header.stamp = "map", stamp
    grid.info.resolution = res
    grid.info.height, grid.info.width = h, w
    grid.info.origin.position.x, grid.info.origin.position.y = origin
    grid.info.origin.orientation.w = 1.0
    grid.data = data.tolist()
    return grid


def goal_msg(gm: Any, goal: tuple[float, float], stamp: Any) -> Any:
    """The episode's target as a geometry_msgs/PoseStamped in the map frame."""
    g = gm.PoseStamped()
    g.header.frame_id, g.header.stamp = "map", stamp
    g.pose.position.x, g.pose.position.y = goal
    g.pose.orientation.w = 1.0
    return g


def transform_stamped(gm: Any, parent: str, child: str, x: float, y: float, yaw: float, stamp: Any) -> Any:
    """A geometry_msgs/TransformStamped ``parent`` -> ``child`` (m, rad)."""
    t = gm.TransformStamped()
    t.header.frame_id, t.child_frame_id = parent, child
    t.header.stamp = stamp
    t.transform.translation.x, t.transform.translation.y = x, y
    qx, qy, qz, qw = quaternion_from_yaw(yaw)
    t.transform.rotation.x, t.transform.rotation.y = qx, qy
    t.transform.rotation.z, t.transform.rotation.w = qz, qw
    return t


def scan_msg(sm: Any, session: Any, ranges: Any, stamp: Any) -> Any:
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


def odom_msg(nm: Any, s: Any, stamp: Any) -> Any:
    """The odometry pose and the velocity as nav_msgs/Odometry, ``odom`` -> ``base_footprint``."""
    odom = nm.Odometry()
    odom.header.frame_id, odom.header.stamp, odom.child_frame_id = "odom", stamp, "base_footprint"
    odom.pose.pose.position.x, odom.pose.pose.position.y = s.odom[0], s.odom[1]
    o = odom.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(s.odom[2])
    odom.twist.twist.linear.x, odom.twist.twist.angular.z = s.v, s.w
    return odom


def image_msg(sm: Any, frame: np.ndarray, stamp: Any) -> Any:
    """A camera frame (H, W, 3) uint8 as an rgb8 sensor_msgs/Image."""
    img = sm.Image()
    img.header.frame_id, img.header.stamp = "camera", stamp
    img.height, img.width = int(frame.shape[0]), int(frame.shape[1])
    img.encoding, img.is_bigendian, img.step = "rgb8", 0, int(frame.shape[1]) * 3
    img.data = np.ascontiguousarray(frame).tobytes()
    return img
