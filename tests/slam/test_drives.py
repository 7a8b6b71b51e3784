"""Reading drives (CARMEN logs, ROS bags) and the relation metric, on hand-made files with known contents."""

from __future__ import annotations

import gzip
import lzma
import math
import pathlib

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.slam.logs import SlamInputError, read_bag, read_carmen
from hybridnav.slam.metrics import align_2d, read_poses, read_relations, relation_errors, score_relations

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "slam"


def _flaser(t: float, ranges: list[float], odom: tuple[float, float, float]) -> str:
    x, y, th = odom
    return f"FLASER {len(ranges)} {' '.join(map(str, ranges))} {x} {y} {th} {x} {y} {th} {t} host {t}\n"


def test_carmen_flaser_lines_give_scans_odometry_and_stamps(tmp_path: pathlib.Path) -> None:
    text = "# comment\nPARAM robot_frontlaser_offset 0.0 nohost 0\nODOM 0 0 0 0 0 0 1.0 host 1.0\n"
    text += _flaser(1.5, [1.0, 2.0, 81.83, 3.0], (0.0, 0.0, 0.1))
    text += _flaser(2.0, [1.1, float("nan"), -1.0, 3.1], (0.5, 0.2, 0.2))
    text += _flaser(1.9, [1.2, 2.2, 2.3, 3.2], (0.6, 0.2, 0.2))  # out of order: kept, counted
    text += _flaser(2.0, [1.2, 2.2, 2.3, 3.2], (0.7, 0.2, 0.2))  # a repeated stamp: skipped, counted
    text += "FLASER 4 1.0 2.0\n"  # truncated: skipped, counted
    for name, data in (("a.log", text.encode()), ("a.log.gz", gzip.compress(text.encode())),
                       ("a.clf.xz", lzma.compress(text.encode()))):  # fmt: skip
        (tmp_path / name).write_bytes(data)
        d = read_carmen(tmp_path / name)
        assert len(d) == 3 and d.out_of_order == 1
        assert d.skipped == {"repeated stamp": 1, "malformed line": 1}
        assert d.bad_readings == 2  # NaN and the negative range
        np.testing.assert_allclose(d.times, [1.5, 2.0, 1.9])
        np.testing.assert_allclose(d.odom[1], [0.5, 0.2, 0.2])
        np.testing.assert_allclose(d.angles, -math.pi / 2 + np.arange(4) * math.pi / 4)
        # the no-return reading (81.83) and the bad ones are not points
        assert d.points(0, 20.0).shape == (3, 2) and d.points(1, 20.0).shape == (2, 2)
        np.testing.assert_allclose(d.points(0, 20.0)[0], [1.0 * math.cos(-math.pi / 2), -1.0], atol=1e-12)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("", "no laser lines"),
        ("ODOM 0 0 0 0 0 0 1.0 h 1.0\n", "no laser lines"),
        ("FLASER 3 1 2\nFLASER x\n", "0 usable scans"),
        ("\x00\xff garbage", "no laser lines"),
    ],
)
def test_carmen_bad_logs_are_one_line_errors(tmp_path: pathlib.Path, text: str, says: str) -> None:
    f = tmp_path / "bad.log"
    f.write_text(text)
    with pytest.raises(SlamInputError, match=says) as e:
        read_carmen(f)
    assert str(f) in str(e.value) and "\n" not in str(e.value)


def test_carmen_corrupt_compression_is_an_error(tmp_path: pathlib.Path) -> None:
    f = tmp_path / "x.log.xz"
    f.write_bytes(lzma.compress(b"FLASER 2 1 1 0 0 0 0 0 0 1 h 1\n" * 50)[:-30])
    with pytest.raises(SlamInputError, match="x.log.xz"):
        read_carmen(f)
    with pytest.raises(SlamInputError, match="no such file"):
        read_carmen(tmp_path / "missing.log")


def test_the_intel_excerpt_reads_as_shipped() -> None:
    d = read_carmen(DATA / "intel_excerpt.log.xz")
    assert len(d) == 800 and d.ranges.shape == (800, 180) and d.skipped == {}
    assert np.isfinite(d.odom).all() and (d.range_max == pytest.approx(81.0))


def _bag(path: pathlib.Path, scans: list[tuple[float, list[float]]], odoms: list[tuple[float, float]],
         angle_max: float | None = None) -> pathlib.Path:  # fmt: skip
    """A rosbag2 (MCAP) with LaserScans on /scan and Odometry along x on /odom."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from hybridnav.ros2 import msgs as M

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cs = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for t, x in odoms:
            o = M.Odometry(
                header=M.Header(stamp=M.stamp(t)), pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=x)))
            )
            w.write(co, int(t * 1e9), o.serialize())
        for t, r in scans:
            n = len(r)
            amax = angle_max if angle_max is not None else -1.0 + 0.5 * (n - 1)
            s = M.LaserScan(header=M.Header(stamp=M.stamp(t), frame_id="laser"), angle_min=-1.0, angle_max=amax,
                            angle_increment=0.5, range_min=0.1, range_max=10.0, ranges=r)  # fmt: skip
            w.write(cs, int(t * 1e9), s.serialize())
    return path


@needs_extra("slam")
def test_a_rosbag2_gives_scans_with_interpolated_odometry(tmp_path: pathlib.Path) -> None:
    bag = _bag(tmp_path / "b", [(1.5, [1.0, 2.0, float("inf")]), (2.5, [1.0, 2.0, 3.0]), (9.0, [1.0, 1.0, 1.0])],
               [(1.0, 0.0), (2.0, 1.0), (3.0, 3.0)])  # fmt: skip
    d = read_bag(bag)
    assert len(d) == 2 and d.skipped == {"no odometry at its stamp": 1}
    np.testing.assert_allclose(d.odom[:, 0], [0.5, 2.0])
    np.testing.assert_allclose(d.angles, [-1.0, -0.5, 0.0])
    assert d.points(0, 20.0).shape == (2, 2)  # +inf is "no return"
    assert d.bad_readings == 0


@needs_extra("slam")
def test_bags_without_scans_or_odometry_or_with_inconsistent_scans_are_errors(tmp_path: pathlib.Path) -> None:
    with pytest.raises(SlamInputError, match="no sensor_msgs/LaserScan on /scan"):
        read_bag(_bag(tmp_path / "a", [], [(1.0, 0.0)]))
    with pytest.raises(SlamInputError, match="no odometry"):
        read_bag(_bag(tmp_path / "b", [(1.0, [1.0, 2.0])], []))
    with pytest.raises(SlamInputError, match="range count unlike its angles"):
        read_bag(_bag(tmp_path / "c", [(1.0, [1.0, 2.0]), (1.5, [1.0, 2.0])], [(0.0, 0.0), (2.0, 1.0)], angle_max=3.0))
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 99}")
    with pytest.raises(SlamInputError, match="cannot read the bag"):
        read_bag(tmp_path / "d")


def test_relation_errors_on_hand_made_cases(tmp_path: pathlib.Path) -> None:
    # three poses on a line turning; relations that are exact, one 0.1 m off along its own x, one 2 deg off
    times = np.array([0.0, 1.0, 2.0])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, math.pi / 2], [1.0, 1.0, math.pi]])
    rel = np.array([[0.0, 1.0, 1.0, 0.0, 0, 0, 0, math.pi / 2],
                    [1.0, 2.0, 1.1, 0.0, 0, 0, 0, math.pi / 2],
                    [0.0, 2.0, 1.0, 1.0, 0, 0, 0, math.pi - math.radians(2.0)],
                    [0.0, 5.0, 1.0, 1.0, 0, 0, 0, 0.0]])  # fmt: skip
    tr, rot, missing = relation_errors(times, poses, rel)
    assert missing == 1
    np.testing.assert_allclose(tr, [0.0, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.degrees(rot), [0.0, 0.0, 2.0], atol=1e-9)
    s = score_relations(times, poses, rel)
    assert s.relations == 3 and s.trans_mean_m == pytest.approx(0.1 / 3) and s.rot_mean_deg == pytest.approx(2 / 3)
    # the metric does not depend on the map frame
    c, sn = math.cos(0.7), math.sin(0.7)
    moved = np.column_stack((3 + c * poses[:, 0] - sn * poses[:, 1], -2 + sn * poses[:, 0] + c * poses[:, 1],
                             poses[:, 2] + 0.7))  # fmt: skip
    tr2, rot2, _ = relation_errors(times, moved, rel)
    np.testing.assert_allclose(tr2, tr, atol=1e-12)
    np.testing.assert_allclose(rot2, rot, atol=1e-12)
    # files: poses.txt and relations, and their errors
    (tmp_path / "poses.txt").write_text(
        "".join(f"{t} {p[0]} {p[1]} {p[2]}\n" for t, p in zip(times, poses, strict=True))
    )
    (tmp_path / "rel").write_text("\n".join(" ".join(map(str, r)) for r in rel))
    t_read, p_read = read_poses(tmp_path / "poses.txt")
    np.testing.assert_allclose(p_read, poses)
    assert read_relations(tmp_path / "rel").shape == (4, 8)
    (tmp_path / "bad").write_text("1 2 3\n")
    with pytest.raises(SlamInputError, match="bad:1: 3 fields"):
        read_relations(tmp_path / "bad")
    (tmp_path / "nan").write_text("1 nan 3 4\n")
    with pytest.raises(SlamInputError, match="not finite"):
        read_poses(tmp_path / "nan")


def test_alignment_recovers_a_rigid_motion() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(-5, 5, (50, 2))
    c, s = math.cos(-1.1), math.sin(-1.1)
    b = np.column_stack((0.4 + c * a[:, 0] - s * a[:, 1], 2.0 + s * a[:, 0] + c * a[:, 1]))
    tr, rms = align_2d(a, b)
    np.testing.assert_allclose(tr, [0.4, 2.0, -1.1], atol=1e-9)
    assert rms < 1e-9


def test_map_agreement_counts_cells_within_one_cell() -> None:
    from hybridnav.slam.metrics import map_agreement

    truth = np.zeros((6, 6), bool)
    truth[2, 1:5] = True  # a wall of 4 cells
    built = np.zeros((6, 6), bool)
    built[3, 1:3] = True  # half of it, one cell off, and one stray cell
    built[5, 5] = True
    complete, precise = map_agreement(built, truth)
    assert complete == pytest.approx(3 / 4) and precise == pytest.approx(2 / 3)
