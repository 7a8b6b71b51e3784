"""``hybridnav ros record`` (a session's topics to a rosbag) and ``hybridnav ros metrics`` (evaluate-style
figures from one). Uses ROS 1's own ``rosbag`` Python package (Debian: python3-rosbag)."""

from __future__ import annotations

import math
import os
import pathlib
import threading
import time
import types
from collections.abc import Sequence
from typing import Any

from hybridnav.errors import HybridnavError
from hybridnav.node import convert
from hybridnav.ros1 import import_rospy

DEFAULT_TOPICS = (
    "/scan",
    "/odom",
    "/cmd_vel",
    "/move_base_simple/goal",
    "/hybridnav_navigator/mode",
    "/hybridnav_navigator/path",
    "/hybridnav_sim/status",
)


def record(out: str, topics: Sequence[str] = DEFAULT_TOPICS, duration_s: float = 0.0) -> int:
    """Write every message on ``topics`` to the bag ``out`` (each with its receive time) until ``duration_s``
    wall seconds pass (0: until ROS shuts down). Returns the number of messages written. As ``rosbag record``, it
    writes ``out.active`` and renames it to ``out`` once the bag is closed (indexed): a killed recording leaves
    ``out.active``, which ``rosbag reindex`` recovers, never a half-written ``out``."""
    rospy = import_rospy()
    import rosbag

    from hybridnav.ros1 import require_master

    require_master()
    rospy.init_node("hybridnav_record", anonymous=True)
    active = out + ".active"
    bag = rosbag.Bag(active, "w")
    lock = threading.Lock()  # rospy runs each topic's callbacks in its own thread; rosbag.Bag is not thread-safe
    count = [0]
    closed: list[bool] = []

    def writer(topic: str) -> Any:
        def cb(msg: Any) -> None:
            # AnyMsg keeps the serialized bytes; its connection header names the type and carries its definition,
            # so the bag stores the original message of any type, as `rosbag record` does
            h = msg._connection_header
            header = {k: h[k] for k in ("type", "md5sum", "message_definition")}
            pytype = types.SimpleNamespace(_md5sum=h["md5sum"], _full_text=h["message_definition"])
            raw = (h["type"], bytes(msg._buff), h["md5sum"], pytype)
            with lock:
                if closed:
                    return
                bag.write(topic, raw, rospy.Time.now(), raw=True, connection_header={"topic": topic, **header})
                count[0] += 1

        return cb

    subs = [rospy.Subscriber(t, rospy.AnyMsg, writer(t), queue_size=100) for t in topics]
    t0 = time.monotonic()
    try:
        while not rospy.is_shutdown() and (duration_s <= 0 or time.monotonic() - t0 < duration_s):
            time.sleep(0.05)
    finally:
        for s in subs:
            s.unregister()
        with lock:
            closed.append(True)
            bag.close()
        os.replace(active, out)
    return count[0]


def metrics(path: str, reach_m: float = 0.3) -> dict[str, Any]:
    """From a recorded bag, ROS 1 (``.bag``) or ROS 2 (a rosbag2 folder, MCAP or sqlite3): duration, path length,
    final distance to the goal, success (within ``reach_m``), closest LiDAR return, commands sent and the
    simulator's own verdict when its status was recorded."""
    from hybridnav.config import ConfigError

    p = pathlib.Path(path)
    if not p.exists():
        raise ConfigError(f"bag {path} does not exist")
    try:
        messages = _ros2_messages(p) if p.is_dir() or p.suffix in (".mcap", ".db3") else _ros1_messages(path)
        goal, poses, min_range, cmds, status = _read_session(messages)
    except HybridnavError:
        raise
    except Exception as e:  # rosbag, rosbags and genpy raise a dozen types for a truncated or corrupt bag
        detail = " ".join(str(e).split()) or type(e).__name__
        raise ConfigError(f"{path}: not a readable bag ({detail})") from e
    if not poses:
        raise ConfigError(f"{path}: no /odom messages recorded")
    length = sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(poses, poses[1:], strict=False))
    out: dict[str, Any] = {
        "bag": path,
        "duration_s": poses[-1][0] - poses[0][0],
        "path_length_m": length,
        "odom_messages": len(poses),
        "cmd_vel_messages": cmds,
        "closest_return_m": min_range,
    }
    if goal is not None:
        d = math.hypot(goal[0] - poses[-1][1], goal[1] - poses[-1][2])
        out.update(goal=list(goal), final_distance_m=d, success=d < reach_m)
    if status is not None:
        out["sim"] = {k: status[k] for k in ("success", "collision", "done", "t") if k in status}
    return out


def _ros1_messages(path: str) -> Any:
    """(topic, message, receive time s) of a ROS 1 bag."""
    import_rospy()
    import rosbag

    with rosbag.Bag(path) as bag:
        for topic, msg, t in bag.read_messages(topics=list(_WANTED)):
            yield topic, msg, t.to_sec()


def _ros2_messages(path: pathlib.Path) -> Any:
    """(topic, message, receive time s) of a rosbag2 bag (rosbags' reader and CDR deserializer)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic in _WANTED]
        for conn, t_ns, raw in reader.messages(connections=conns):
            yield conn.topic, reader.deserialize(raw, conn.msgtype), t_ns * 1e-9


_WANTED = ("/move_base_simple/goal", "/odom", "/scan", "/cmd_vel", "/hybridnav_sim/status")


def _read_session(messages: Any) -> tuple[Any, list[tuple[float, float, float]], float, int, Any]:
    """The goal, odometry poses (t, x, y), closest valid return, command count and simulator status of a bag's
    messages; a malformed message is skipped, as the node drops it."""
    import json

    goal = None
    poses: list[tuple[float, float, float]] = []
    min_range = math.inf
    cmds = 0
    status: dict[str, Any] | None = None
    for topic, msg, t in messages:
        try:
            if topic == "/move_base_simple/goal":
                goal = (float(msg.pose.position.x), float(msg.pose.position.y))
            elif topic == "/odom":
                p = convert.pose_from_msg(msg.pose.pose)
                poses.append((t, p.x, p.y))
            elif topic == "/scan":
                s = convert.scan_from_msg(msg)
                v = s.ranges[s.valid()]
                if v.size:
                    min_range = min(min_range, float(v.min()))
            elif topic == "/cmd_vel":
                cmds += 1
            elif topic.endswith("/status"):
                status = json.loads(msg.data)
        except (convert.MessageError, ValueError):
            continue
    return goal, poses, min_range, cmds, status


def convert_bag(src: str, dst: str, storage: str = "mcap") -> None:
    """ROS 1 ``.bag`` -> ROS 2 rosbag2 folder (``storage``: mcap or sqlite3), or back (``rosbags.convert``)."""
    from rosbags.convert import convert
    from rosbags.typesys import Stores, get_typestore

    from hybridnav.config import ConfigError

    s, d = pathlib.Path(src), pathlib.Path(dst)
    if not s.exists():
        raise ConfigError(f"bag {src} does not exist")
    if d.exists():
        raise ConfigError(f"{dst} exists; choose a new name")
    try:
        convert(
            [s], d, dst_storage=storage, dst_version=8 if storage == "sqlite3" else 9, compress=None,
            compress_mode="file", default_typestore=get_typestore(Stores.ROS1_NOETIC), typestore=None,
            exclude_topics=[], include_topics=[], exclude_msgtypes=[], include_msgtypes=[],
        )  # fmt: skip
    except Exception as e:  # rosbags' ConverterError and the readers' own
        raise ConfigError(f"cannot convert {src} to {dst}: {' '.join(str(e).split())}") from e
