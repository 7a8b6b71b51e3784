"""``hybridnav ros2 record --out DIR``: ROS 2 topics over DDS into a rosbag2 bag (MCAP storage, or sqlite3 for
Humble users), written by ``rosbags``; ``hybridnav ros metrics DIR`` reads it as it reads ROS 1 bags.

The bag is written into a temporary folder beside ``DIR`` and renamed to ``DIR`` once closed (its metadata.yaml
written): a killed recording never leaves a half-written ``DIR``. Each message is stored as the CDR bytes it came
in (re-serialized from the received sample: byte-equal, tested), stamped with its receive time."""

from __future__ import annotations

import os
import pathlib
import queue
import shutil
import tempfile
import threading
import time
from collections.abc import Sequence
from typing import Any

from hybridnav.ros2 import msgs as M
from hybridnav.ros2.transport import DEFAULT, LATCHED, SENSOR

#: topic -> (type, QoS profile): what ``ros2 record`` takes by default
TOPICS: dict[str, tuple[type, str]] = {
    "/scan": (M.LaserScan, SENSOR),
    "/odom": (M.Odometry, DEFAULT),
    "/cmd_vel": (M.Twist, DEFAULT),
    "/tf": (M.TFMessage, DEFAULT),
    "/move_base_simple/goal": (M.PoseStamped, LATCHED),
    "/hybridnav_navigator/mode": (M.String, LATCHED),
    "/hybridnav_navigator/path": (M.Path, LATCHED),
    "/hybridnav_sim/status": (M.String, LATCHED),
}


def record2(
    out: str | pathlib.Path,
    topics: Sequence[str] | None = None,
    duration_s: float = 0.0,
    storage: str = "mcap",
    stop: threading.Event | None = None,
) -> int:
    """Record ``topics`` (default :data:`TOPICS`) until ``duration_s`` wall seconds pass or ``stop`` is set;
    returns the number of messages written."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from hybridnav.config import ConfigError
    from hybridnav.procs import stop_on_signals
    from hybridnav.ros2.transport import Ros2Node

    out = pathlib.Path(out)
    if out.exists():
        raise ConfigError(f"--out {out} exists; rosbag2 bags are folders: choose a new name or remove it")
    names = list(topics or TOPICS)
    unknown = [t for t in names if t not in TOPICS]
    if unknown:
        raise ConfigError(f"cannot record {unknown}: known topics are {', '.join(TOPICS)}")
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}.get(storage)
    if plugin is None:
        raise ConfigError(f"--storage must be mcap or sqlite3, got {storage!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = pathlib.Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    tmp = staging / out.name
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    writer = Writer(tmp, version=8 if storage == "sqlite3" else 9, storage_plugin=plugin)
    writer.open()
    count = 0
    conns = {t: writer.add_connection(t, M.ros_type_name(TOPICS[t][0]), typestore=typestore) for t in names}
    node = Ros2Node("hybridnav_record")
    # DDS delivers on its listener threads; the storage (sqlite3 above all) is written from this thread alone
    inbox: queue.SimpleQueue[tuple[str, int, bytes]] = queue.SimpleQueue()

    def take(topic: str) -> Any:
        def cb(msg: Any) -> None:
            inbox.put((topic, time.time_ns(), msg.serialize()))

        return cb

    def drain() -> None:
        nonlocal count
        while True:
            try:
                topic, t_ns, raw = inbox.get_nowait()
            except queue.Empty:
                return
            writer.write(conns[topic], t_ns, raw)
            count += 1

    for t in names:
        cls, profile = TOPICS[t]
        node.subscribe(t, cls, take(t), profile)
    # SIGINT and SIGTERM (a launch system's stop) end the recording with the bag written; a KeyboardInterrupt could
    # not: a process started in the background inherits SIGINT ignored, and SIGTERM killed it with the bag unwritten
    stop = stop_on_signals(stop)
    t0 = time.monotonic()
    try:
        while not stop.is_set() and (duration_s <= 0 or time.monotonic() - t0 < duration_s):
            stop.wait(0.05)
            drain()
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        drain()
        writer.close()
        os.replace(tmp, out)
        shutil.rmtree(staging, ignore_errors=True)
    return count
