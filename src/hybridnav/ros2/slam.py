"""``hybridnav ros2 slam``: :class:`~hybridnav.node.slam.SlamCore` on ROS 2 topics over DDS (no rclpy).

``/scan`` with the sensor-data QoS, ``/odom`` (or ``/tf``) reliable, ``/map`` transient local (a late RViz2 or
navigator gets the newest map), ``/tf`` reliable; stamps are the messages' own (the simulator's clock under
use_sim_time). Parameters: :class:`~hybridnav.node.slam.SlamNodeParams` from ``--params-file`` (ROS 2's
``NODE: {ros__parameters: {...}}``) and ``-p name:=value``.
"""

from __future__ import annotations

import json
import logging
import threading
from typing import Any

from hybridnav.node import convert
from hybridnav.node.slam import SlamCore, SlamNodeParams, warm_up
from hybridnav.types import Pose2D

log = logging.getLogger(__name__)

NODE_NAME = "hybridnav_slam"


def run_slam2(params: SlamNodeParams, stop: threading.Event | None = None) -> int:
    """Map until SIGINT / SIGTERM (or ``stop``), then write the final map to ``params.out``."""
    from hybridnav.procs import stop_on_signals
    from hybridnav.ros2 import msgs as M
    from hybridnav.ros2.transport import LATCHED, SENSOR, Ros2Node

    node = Ros2Node(NODE_NAME)
    map_pub = node.publisher(params.map_topic, M.OccupancyGrid, LATCHED)
    tf_pub = node.publisher("/tf", M.TFMessage)

    def publish_map(grid: Any, stamp: float) -> None:
        h, w = grid.probability.shape
        origin = M.Pose(position=M.Point(x=float(grid.origin[0]), y=float(grid.origin[1])))
        info = M.MapMetaData(
            map_load_time=M.stamp(stamp), resolution=float(grid.resolution), width=w, height=h, origin=origin
        )
        data = convert.grid_to_msg_fields(grid.occupied(), ~grid.free())
        map_pub(M.OccupancyGrid(header=M.Header(stamp=M.stamp(stamp), frame_id=params.map_frame), info=info, data=data))

    def publish_tf(tf: Pose2D, stamp: float) -> None:
        t = M.transform_stamped(params.map_frame, params.odom_frame, tf.x, tf.y, tf.theta, M.stamp(stamp))
        tf_pub(M.TFMessage(transforms=[t]))

    warm = warm_up(params)  # before the first scan: a fresh install compiles the kernels here, not mid-drive
    log.info("hybridnav slam: kernels ready in %.1f s", warm["s"])
    stats_pub = node.publisher(_private(params.stats_topic), M.String) if params.stats_period_s > 0 else None
    stats = None if stats_pub is None else (lambda text: stats_pub(M.String(data=text)))
    core = SlamCore(params, publish_map, publish_tf, stats)

    def on_scan(m: Any) -> None:
        core.on_scan(convert.scan_from_msg(m), M.seconds(m.header.stamp))

    def on_odom(m: Any) -> None:
        core.on_odom(convert.pose_from_msg(m.pose.pose), M.seconds(m.header.stamp))

    def on_tf(m: Any) -> None:
        for t in m.transforms:
            if t.header.frame_id.lstrip("/") == params.odom_frame and t.child_frame_id.lstrip("/") == params.base_frame:
                tr = t.transform.translation
                yaw = convert.yaw_from_quaternion(t.transform.rotation)
                core.on_odom(Pose2D(float(tr.x), float(tr.y), yaw), M.seconds(t.header.stamp))

    node.subscribe(params.scan_topic, M.LaserScan, on_scan, SENSOR)
    if params.odom_source == "odom":
        node.subscribe(params.odom_topic, M.Odometry, on_odom)
    else:
        node.subscribe("/tf", M.TFMessage, on_tf)
    stop = stop_on_signals(stop)
    core.start()
    log.info("hybridnav slam up on ROS 2 (DDS): %s + %s in, %s and %s -> %s out", params.scan_topic,
             params.odom_topic if params.odom_source == "odom" else "/tf", params.map_topic, params.map_frame,
             params.odom_frame)  # fmt: skip
    stop.wait()
    summary = core.shutdown()
    node.close()
    log.info("hybridnav slam: %s", json.dumps(summary))
    if params.out:
        print(f"hybridnav slam: wrote {params.out}/map.yaml ({summary['counts']['scans']} scans, "
              f"{summary['counts']['keyframes']} keyframes)", flush=True)  # fmt: skip
    return 0


def _private(name: str) -> str:
    """ROS 1's private name (``~stats``) as ROS 2's (``~/stats``)."""
    return "~/" + name[1:].lstrip("/") if name.startswith("~") else name
