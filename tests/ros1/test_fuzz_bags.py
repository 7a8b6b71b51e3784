"""ROS 1 and ROS 2 session bags, fuzzed. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import math
import os
import pathlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from extras_skip import needs_extra
from fuzzing import CASES, _bytes_mutations, _expect_ours

_BAG: list[bytes] = []
_BAG2: list[pathlib.Path] = []


@pytest.mark.skipif(
    os.environ.get("HYBRIDNAV_REQUIRE_ROS") != "1" and not __import__("hybridnav.ros1").ros1.ros_available(),
    reason="ROS 1 is not installed (HYBRIDNAV_REQUIRE_ROS=1 makes this a failure)",
)
@given(data=st.data())
def test_ros_bag_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``hybridnav ros metrics`` on truncated, corrupted and random bags."""
    from hybridnav.ros1.record import metrics

    CASES["ROS 1 bag"] += 1
    path = tmp_path_factory.mktemp("bag") / "s.bag"
    path.write_bytes(_bytes_mutations(data, _bag_bytes()))
    got = _expect_ours(metrics, str(path))
    if got is not None:
        assert got["odom_messages"] >= 1 and math.isfinite(got["path_length_m"])


def _bag_bytes() -> bytes:
    """A small valid session bag: a goal, odometry, scans and commands."""
    if not _BAG:
        import tempfile

        from hybridnav.ros1 import import_rospy

        rospy = import_rospy()
        import geometry_msgs.msg as gm
        import nav_msgs.msg as nm
        import rosbag
        import sensor_msgs.msg as sm

        with tempfile.TemporaryDirectory() as d:
            f = pathlib.Path(d) / "s.bag"
            with rosbag.Bag(str(f), "w") as bag:
                g = gm.PoseStamped()
                g.pose.position.x = 1.0
                bag.write("/move_base_simple/goal", g, rospy.Time(1))
                for i in range(5):
                    o = nm.Odometry()
                    o.pose.pose.position.x, o.pose.pose.orientation.w = 0.1 * i, 1.0
                    bag.write("/odom", o, rospy.Time(1 + i))
                    s = sm.LaserScan(angle_min=0.0, angle_max=3.0, angle_increment=1.0, range_min=0.1, range_max=3.5)
                    s.ranges = [1.0, 2.0, 3.0, 1.5]
                    bag.write("/scan", s, rospy.Time(1 + i))
                    bag.write("/cmd_vel", gm.Twist(), rospy.Time(1 + i))
            _BAG.append(f.read_bytes())
    return _BAG[0]


@given(data=st.data())
@needs_extra("ros2")
def test_ros2_bag_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``hybridnav ros metrics`` on rosbag2 bags (MCAP) whose data file or metadata is truncated or corrupted."""
    import shutil

    from hybridnav.ros1.record import metrics

    CASES["ROS 2 bag"] += 1
    src = _ros2_bag()
    bag = tmp_path_factory.mktemp("bag2") / "s"
    shutil.copytree(src, bag)
    target = data.draw(st.sampled_from(sorted(p.name for p in bag.iterdir())))
    (bag / target).write_bytes(_bytes_mutations(data, (bag / target).read_bytes()))
    got = _expect_ours(metrics, str(bag))
    if got is not None:
        assert got["odom_messages"] >= 1 and math.isfinite(got["path_length_m"])


def _ros2_bag() -> pathlib.Path:
    """A small valid rosbag2 (MCAP): odometry and commands, written by rosbags from our CDR bytes."""
    if not _BAG2:
        import tempfile

        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        from hybridnav.ros2 import msgs as M

        path = pathlib.Path(tempfile.mkdtemp()) / "s"
        ts = get_typestore(Stores.ROS2_HUMBLE)
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
            cmd = w.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=ts)
            for i in range(5):
                o = M.Odometry(pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=0.1 * i))))
                w.write(odom, (1 + i) * 10**9, o.serialize())
                w.write(cmd, (1 + i) * 10**9, M.Twist().serialize())
        _BAG2.append(path)
    return _BAG2[0]
