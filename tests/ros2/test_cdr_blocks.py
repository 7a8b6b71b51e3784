"""Primitive sequences read and written as blocks (hybridnav.ros2.cdr): the same bytes as rosbags' CDR serializer
(independent of cyclonedds), both byte orders, real sizes (a 1,440-beam scan, a 640 x 480 frame, a 4 Mcell map),
non-finite ranges kept, and the XCDR2 form the same as cyclonedds' own element-by-element machine."""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np
import pytest

from extras_skip import require_extra

require_extra("ros2", "cyclonedds")
require_extra("ros2", "rosbags")

from rosbags.typesys import Stores, get_typestore

from hybridnav.ros2 import cdr
from hybridnav.ros2 import msgs as M

TS = get_typestore(Stores.ROS2_HUMBLE)


def _theirs(msg: Any, little: bool = True) -> bytes:
    """``msg`` serialized by rosbags (ROS 2 Humble's definitions)."""
    T = TS.types
    h = T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=msg.header.stamp.sec, nanosec=msg.header.stamp.nanosec),
        frame_id=msg.header.frame_id,
    )
    if isinstance(msg, M.LaserScan):
        rtype = "sensor_msgs/msg/LaserScan"
        r = T[rtype](h, msg.angle_min, msg.angle_max, msg.angle_increment, msg.time_increment, msg.scan_time,
                     msg.range_min, msg.range_max, np.asarray(msg.ranges, np.float32),
                     np.asarray(msg.intensities, np.float32))  # fmt: skip
    elif isinstance(msg, M.Image):
        rtype = "sensor_msgs/msg/Image"
        data = _values(msg.data).astype(np.uint8)
        r = T[rtype](h, msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, data)
    else:
        rtype = "nav_msgs/msg/OccupancyGrid"
        i, o = msg.info, msg.info.origin
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=o.position.x, y=o.position.y, z=o.position.z),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=o.orientation.w),
        )
        t = T["builtin_interfaces/msg/Time"](sec=i.map_load_time.sec, nanosec=i.map_load_time.nanosec)
        info = T["nav_msgs/msg/MapMetaData"](t, i.resolution, i.width, i.height, pose)
        r = T[rtype](h, info, np.asarray(msg.data, np.int8))
    return bytes(TS.serialize_cdr(r, rtype, little_endian=little))


def _values(v: Any) -> np.ndarray:
    return np.frombuffer(v, np.uint8) if isinstance(v, bytes) else np.asarray(v)


def _messages(rng: np.random.Generator) -> list[Any]:
    header = M.Header(stamp=M.Time(sec=12, nanosec=345), frame_id="base_scan")
    ranges = rng.uniform(0.1, 12.0, 1440).astype(np.float32)
    ranges[[3, 50, 900]] = [np.inf, np.nan, -np.inf]
    frame = rng.integers(0, 256, 640 * 480 * 3, dtype=np.uint8).tobytes()
    cells = rng.choice(np.array([-1, 0, 100], np.int8), 2000 * 2000)
    info = M.MapMetaData(resolution=0.05, width=2000, height=2000)
    return [
        M.LaserScan(
            header=header,
            angle_min=-3.14,
            angle_max=3.14,
            angle_increment=0.0044,
            range_min=0.12,
            range_max=12.0,
            ranges=ranges,
            intensities=rng.uniform(0, 1, 1440).astype(np.float32),
        ),
        M.LaserScan(header=header, ranges=list(map(float, ranges[:7])), intensities=[]),  # a list, no intensities
        M.LaserScan(header=header),  # empty
        M.Image(header=header, height=480, width=640, encoding="rgb8", step=1920, data=frame),
        M.Image(header=header, height=1, width=3, encoding="mono8", step=3, data=[1, 2, 255]),  # a list of ints
        M.OccupancyGrid(header=header, info=info, data=cells),
        M.OccupancyGrid(header=header, data=[]),
    ]


def test_blocks_are_installed_in_this_cyclonedds() -> None:
    assert M.BLOCKS_INSTALLED
    m = M.LaserScan.deserialize(M.LaserScan(ranges=[1.0, 2.0]).serialize())
    assert isinstance(m.ranges, array) and list(m.ranges) == [1.0, 2.0]
    assert isinstance(M.Image.deserialize(M.Image(data=b"\x01").serialize()).data, bytes)


@pytest.mark.parametrize("little", [True, False], ids=["little-endian", "big-endian"])
def test_blocks_match_rosbags_byte_for_byte_and_read_back_what_rosbags_writes(little: bool) -> None:
    for msg in _messages(np.random.default_rng(1)):
        theirs = _theirs(msg, little)
        if little:
            assert msg.serialize() == theirs, type(msg).__name__
        back = type(msg).deserialize(theirs)
        for name in M.BLOCKS[type(msg)]:
            want, got = _values(getattr(msg, name)), getattr(back, name)
            if isinstance(got, bytes):
                assert got == want.astype(np.uint8).tobytes(), name
            else:
                np.testing.assert_array_equal(np.asarray(got), want.astype(np.asarray(got).dtype), err_msg=name)
        assert back.header == msg.header


def test_xcdr2_bytes_are_those_of_cyclonedds_own_element_machine() -> None:
    """The v2 form (no ROS 2 node writes it; cyclonedds may) against a machine built afresh, element by element."""
    from cyclonedds.idl._builder import Builder
    from cyclonedds.idl._support import Buffer

    for msg in _messages(np.random.default_rng(2))[1:5]:  # small enough for the slow machine
        ref = Builder.build_machines(type(msg))[1]
        for name in M.BLOCKS[type(msg)]:
            assert not isinstance(ref.members_machines[name], cdr.BlockSequence)
        slow = Buffer(align_max=4)
        plain = type(msg)(**{k: getattr(msg, k) for k in msg.__dataclass_fields__})
        for name in M.BLOCKS[type(msg)]:  # the slow machine wants lists
            v = getattr(plain, name)
            setattr(plain, name, list(v) if not isinstance(v, bytes) else v)
        ref.serialize(slow, plain)
        ours = msg.serialize(use_version_2=True)
        assert ours[4:] == bytes(slow.asbytes()), type(msg).__name__


def test_install_leaves_a_struct_alone_where_a_field_is_not_there() -> None:
    assert not cdr.install(M.String, {"nope": "uint8"})
    assert M.String.deserialize(M.String(data="x").serialize()).data == "x"
