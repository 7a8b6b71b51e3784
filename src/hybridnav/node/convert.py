"""ROS message <-> hybridnav values, without importing rospy (the messages are read by their fields, so these
functions are tested with plain objects and work with any ROS 1 message class of the same layout).

Frames and units follow REP 103 / 105: x forward, y left, angles counter-clockwise (rad), m, m/s. A scan's ranges
follow REP 117: ``+inf`` = no return within range, ``-inf`` = too close to measure, ``NaN`` = an invalid reading.
They are kept as the navigators read them (:class:`hybridnav.navigation.policy.PolicyNavigator` takes ``NaN`` and
readings below ``range_min`` as an obstacle at ``range_min``, ``+inf`` and readings beyond ``range_max`` as no
return), which is how the simulator's own LiDAR reports them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hybridnav.errors import HybridnavError
from hybridnav.types import LaserScan, Pose2D, Twist
from hybridnav.world.maps import OccupancyGrid


class MessageError(HybridnavError, ValueError):
    """A ROS message that cannot be used (the node logs it and drops the message)."""


def yaw_from_quaternion(q: Any) -> float:
    """Heading (rad, about +z) of a quaternion with fields x, y, z, w."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    if not all(math.isfinite(v) for v in (x, y, z, w)) or (x * x + y * y + z * z + w * w) < 1e-12:
        raise MessageError(f"orientation quaternion ({x}, {y}, {z}, {w}) is not a rotation")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def stamp_of(msg: Any) -> float | None:
    """A message's header stamp (s): ROS 2's sec + nanosec, ROS 1's secs + nsecs; None when it has none or it is
    zero (unstamped, as many publishers leave it)."""
    st = getattr(getattr(msg, "header", None), "stamp", None)
    if st is None:
        return None
    sec = getattr(st, "sec", getattr(st, "secs", 0))
    nsec = getattr(st, "nanosec", getattr(st, "nsecs", 0))
    t = float(sec) + 1e-9 * float(nsec)
    return t if t > 0 and math.isfinite(t) else None


def scan_from_msg(msg: Any) -> LaserScan:
    """A ``sensor_msgs/LaserScan`` as a :class:`LaserScan` (ranges in m at angles in rad, robot frame)."""
    r = np.asarray(msg.ranges, dtype=np.float64)
    inc = float(msg.angle_increment)
    if r.ndim != 1 or r.size == 0:
        raise MessageError("LaserScan with no ranges")
    if not math.isfinite(inc) or inc == 0.0 or not math.isfinite(float(msg.angle_min)):
        raise MessageError(f"LaserScan angle_min / angle_increment must be finite and non-zero, got {inc}")
    rmin, rmax = float(msg.range_min), float(msg.range_max)
    if not (math.isfinite(rmin) and math.isfinite(rmax) and 0.0 <= rmin < rmax):
        raise MessageError(f"LaserScan range_min / range_max must satisfy 0 <= min < max, got {rmin}, {rmax}")
    amin = float(msg.angle_min)
    amax = getattr(msg, "angle_max", None)
    if amax is not None:
        # angle_max = angle_min + (N - 1) * increment; one beam of slack for drivers that count the end twice
        span = (float(amax) - amin) / inc + 1.0 if math.isfinite(float(amax)) else math.nan
        if not abs(span - r.size) <= 1.01:
            raise MessageError(
                f"LaserScan has {r.size} ranges, but angle_min {amin:.4f} .. angle_max {float(amax):.4f} rad at "
                f"{inc:.6f} rad per beam spans {span:.0f}: the scanner's driver is misconfigured; the robot stops"
            )
    if not np.any((r >= rmin) & ~np.isnan(r)):
        raise MessageError(f"LaserScan has no valid range (all {r.size} NaN or below range_min); the robot stops")
    angles = amin + inc * np.arange(r.size)
    return LaserScan(r, angles, rmin, rmax)


def image_from_msg(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8 or mono8) as an RGB uint8 array (H, W, 3), without
    cv_bridge."""
    enc = str(msg.encoding).lower()
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc3": 3, "8uc1": 1}.get(enc)
    if channels is None:
        raise MessageError(f"image encoding {msg.encoding!r} not supported (use rgb8, bgr8, rgba8, bgra8 or mono8)")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if h <= 0 or w <= 0 or step < w * channels or buf.size < step * h:
        raise MessageError(f"image {w}x{h} ({enc}, step {step}) does not match its {buf.size} data bytes")
    img = buf[: step * h].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
    if channels == 1:
        return np.repeat(img, 3, axis=2)
    if enc.startswith("bgr"):
        img = img[..., 2::-1]
    return np.ascontiguousarray(img[..., :3])


def pose_from_msg(pose: Any) -> Pose2D:
    """A ``geometry_msgs/Pose`` as a planar :class:`Pose2D` (x, y in m, heading in rad)."""
    p = pose.position
    x, y = float(p.x), float(p.y)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MessageError(f"pose position ({x}, {y}) is not finite")
    return Pose2D(x, y, yaw_from_quaternion(pose.orientation))


def pose_spread_from_msg(msg: Any) -> tuple[float, float] | None:
    """The spread of a ``geometry_msgs/PoseWithCovariance`` (m per axis, rad): the square roots of the larger of its
    x and y variances and of its yaw variance; None where the covariance is zero (RViz's pose tool sends 0.25 m^2 and
    0.0685 rad^2) or not a spread (negative, non-finite)."""
    cov = [float(c) for c in msg.covariance]
    if len(cov) != 36:
        return None
    sxx, syy, stt = cov[0], cov[7], cov[35]
    if not all(math.isfinite(v) and v > 0.0 for v in (sxx, syy, stt)):
        return None
    return math.sqrt(max(sxx, syy)), math.sqrt(stt)


def twist_from_odom(msg: Any) -> Twist:
    """The body-frame velocity of a ``nav_msgs/Odometry`` (v forward m/s, w rad/s)."""
    v, w = float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise MessageError(f"odometry twist ({v}, {w}) is not finite")
    return Twist(v, w)


def grid_from_msg(msg: Any) -> OccupancyGrid:
    """A ``nav_msgs/OccupancyGrid`` as an :class:`OccupancyGrid` (row 0 = the bottom row, as in ROS)."""
    info = msg.info
    h, w, res = int(info.height), int(info.width), float(info.resolution)
    data = np.asarray(msg.data, dtype=np.int16)
    if h <= 0 or w <= 0 or data.size != h * w:
        raise MessageError(f"OccupancyGrid {w}x{h} holds {data.size} cells")
    if not (math.isfinite(res) and res > 0):
        raise MessageError(f"OccupancyGrid resolution must be > 0, got {res}")
    o = pose_from_msg(info.origin)
    grid = np.clip(data, -1, 100).astype(np.int8).reshape(h, w)
    return OccupancyGrid(grid, res, (o.x, o.y, o.theta), source="/map")


def grid_to_msg_fields(occupied: np.ndarray, unknown: np.ndarray | None = None) -> np.ndarray:
    """ROS OccupancyGrid ``data`` (row-major, row 0 bottom; int8, one row after another): 100 occupied, 0 free, -1
    unknown. (A ROS 2 message takes the array as it is; rospy wants ``.tolist()``.)"""
    data = np.where(occupied, 100, 0).astype(np.int8)
    if unknown is not None:
        data[unknown & ~occupied] = -1
    return data.ravel()
