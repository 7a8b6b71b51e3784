"""Recorded drives for SLAM: a 2D LiDAR's scans with the wheel odometry at each scan, read from a CARMEN log
(the standard SLAM benchmark sets: ``.log``, ``.clf``, optionally ``.gz`` / ``.xz`` / ``.bz2`` compressed or one
log in a ``.tar.*``) or a ROS bag (a ROS 1 ``.bag`` or a rosbag2 folder: ``sensor_msgs/LaserScan`` and
``nav_msgs/Odometry``, or ``/tf`` ``odom -> base`` when there is no odometry topic).

Frames: the odometry pose (x, y, yaw; m, rad) is the robot's base in the odometry frame; a scan's beam angles
(rad) are in the laser's frame, which sits at ``Drive.mount`` (x, y, yaw) on the base. Readings that cannot be
trusted (NaN, inf, negative, below the sensor's minimum) are NaN in ``Drive.ranges`` and counted; readings at or
beyond the sensor's maximum are "no return" (kept, never a hit)."""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import math
import pathlib
import tarfile
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np

from hybridnav.errors import HybridnavError
from hybridnav.geometry import wrap_angle


class SlamInputError(HybridnavError, ValueError):
    """A drive that cannot be read or mapped: the message names the file and what is wrong."""


#: a SICK LMS reports 81.83 m where nothing returned; CARMEN's FLASER lines carry no maximum of their own
CARMEN_NO_RETURN_M = 81.0


@dataclass
class Drive:
    """A recorded drive: ``n`` scans of ``b`` beams with the odometry pose at each (see the module's frames)."""

    source: str
    times: np.ndarray  #: (n,) s, the scans' stamps
    ranges: np.ndarray  #: (n, b) float32 m; NaN where a reading could not be trusted
    angles: np.ndarray  #: (b,) rad, laser frame
    odom: np.ndarray  #: (n, 3) odometry pose of the base at each scan (m, m, rad)
    range_max: float  #: m; a reading at or beyond it is "no return"
    range_min: float = 0.0  #: m
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: the laser on the base (m, m, rad)
    #: scans left out, by reason (duplicate stamp, wrong beam count, no odometry, malformed line, ...)
    skipped: dict[str, int] = field(default_factory=dict)
    #: readings that could not be trusted (NaN / inf / negative / below range_min), over all kept scans
    bad_readings: int = 0
    #: kept scans whose stamp is earlier than the previous scan's (kept in recording order)
    out_of_order: int = 0

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def points(self, i: int, max_range_m: float) -> np.ndarray:
        """Scan ``i``'s returns within ``max_range_m`` as (k, 2) points in the base frame (m)."""
        r = self.ranges[i].astype(np.float64)
        ok = np.isfinite(r) & (r < min(max_range_m, self.range_max)) & (r > max(self.range_min, 0.0))
        a = self.angles[ok] + self.mount[2]
        rr = r[ok]
        return np.column_stack((self.mount[0] + rr * np.cos(a), self.mount[1] + rr * np.sin(a)))

    def slice(self, start: int, stop: int) -> Drive:
        """Scans ``start:stop`` (the counts stay those of the whole drive)."""
        return Drive(
            self.source,
            self.times[start:stop],
            self.ranges[start:stop],
            self.angles,
            self.odom[start:stop],
            self.range_max,
            self.range_min,
            self.mount,
            dict(self.skipped),
            self.bad_readings,
            self.out_of_order,
        )


class DriveBuilder:
    """Collects scans in recording order, checks them, and makes the :class:`Drive`."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.times: list[float] = []
        self.ranges: list[np.ndarray] = []
        self.odom: list[tuple[float, float, float]] = []
        self.angles: np.ndarray | None = None
        self.range_max = math.inf
        self.range_min = 0.0
        self.skipped: Counter[str] = Counter()
        self.bad = 0
        self.out_of_order = 0
        self._seen: set[float] = set()

    def add(self, t: float, ranges: np.ndarray, angles: np.ndarray, odom: tuple[float, float, float]) -> None:
        if not (math.isfinite(t) and all(math.isfinite(v) for v in odom)):
            self.skipped["non-finite stamp or odometry"] += 1
            return
        if self.angles is None:
            self.angles = angles
        elif angles.shape != self.angles.shape or not np.allclose(angles, self.angles, atol=1e-6):
            self.skipped["beam count or angles unlike the first scan's"] += 1
            return
        if t in self._seen:
            self.skipped["repeated stamp"] += 1
            return
        if self.times and t < self.times[-1]:
            self.out_of_order += 1
        r = np.asarray(ranges, np.float64)
        bad = ~np.isfinite(r) | (r < max(self.range_min, 0.0))
        bad &= ~(np.isposinf(r))  # +inf is ROS's "no return" (REP 117), not a fault
        self.bad += int(bad.sum())
        r = np.where(bad, np.nan, np.where(np.isposinf(r), self.range_max, r))
        self._seen.add(t)
        self.times.append(t)
        self.ranges.append(r.astype(np.float32))
        self.odom.append(odom)

    def drive(self, min_scans: int = 2) -> Drive:
        if len(self.times) < min_scans or self.angles is None:
            why = ", ".join(f"{k}: {v}" for k, v in self.skipped.items()) or "none found"
            raise SlamInputError(
                f"{self.source}: {len(self.times)} usable scans (skipped: {why}); a map needs at least {min_scans}"
            )
        return Drive(
            self.source,
            np.asarray(self.times),
            np.stack(self.ranges),
            self.angles,
            np.asarray(self.odom, np.float64),
            float(self.range_max),
            float(self.range_min),
            skipped=dict(self.skipped),
            bad_readings=self.bad,
            out_of_order=self.out_of_order,
        )


# ---------------------------------------------------------------- CARMEN


def _open_text(path: pathlib.Path) -> IO[str]:
    name = path.name.lower()
    if ".tar" in name or name.endswith(".tgz"):
        tar = tarfile.open(path)  # noqa: SIM115  (the text stream returned keeps it open)
        members = [m for m in tar.getmembers() if m.isfile()]
        logs = [m for m in members if m.name.lower().endswith((".log", ".clf"))] or members
        if len(logs) != 1:
            raise SlamInputError(f"{path}: a tar archive must hold one CARMEN log, found {len(logs)}")
        f = tar.extractfile(logs[0])
        assert f is not None
        return io.TextIOWrapper(f, errors="replace")
    if name.endswith(".gz"):
        return gzip.open(path, "rt", errors="replace")
    if name.endswith(".xz"):
        return lzma.open(path, "rt", errors="replace")
    if name.endswith(".bz2"):
        return bz2.open(path, "rt", errors="replace")
    return open(path, errors="replace")


def _interp_pose(ts: np.ndarray, poses: np.ndarray, t: float) -> tuple[float, float, float] | None:
    """The odometry pose at ``t`` between the two around it (yaw along the shorter way); None outside."""
    if ts.size == 0 or t < ts[0] - 1e-6 or t > ts[-1] + 1e-6:
        return None
    k = int(np.searchsorted(ts, t))
    if k <= 0:
        return tuple(poses[0])  # type: ignore[return-value]
    if k >= ts.size:
        return tuple(poses[-1])  # type: ignore[return-value]
    t0, t1 = ts[k - 1], ts[k]
    a = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
    p0, p1 = poses[k - 1], poses[k]
    dth = wrap_angle(p1[2] - p0[2])
    return (p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]), p0[2] + a * dth)


def read_carmen(path: str | pathlib.Path) -> Drive:
    """A CARMEN log: FLASER (old format: 180 beams over 180 degrees from -90, odometry on the line), ROBOTLASER1
    (odometry on the line) or RAWLASER1..4 lines (odometry interpolated from the ODOM lines); other messages are
    ignored, a malformed or truncated line is skipped and counted."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise SlamInputError(f"{path}: no such file")
    b = DriveBuilder(str(path))
    raw: list[tuple[float, np.ndarray, np.ndarray, float]] = []  # RAWLASER: t, ranges, angles, max
    odom_t: list[float] = []
    odom_p: list[tuple[float, float, float]] = []
    saw_laser = False
    try:
        with _open_text(path) as f:
            for line in f:
                if not line or line[0] == "#":
                    continue
                parts = line.split()
                if not parts:
                    continue
                kind = parts[0]
                try:
                    if kind == "ODOM":
                        odom_p.append((float(parts[1]), float(parts[2]), float(parts[3])))
                        odom_t.append(float(parts[7]))
                    elif kind == "FLASER":
                        saw_laser = True
                        n = int(parts[1])
                        if n <= 0 or len(parts) < 2 + n + 7:
                            raise ValueError(f"{len(parts) - 2} fields for {n} ranges")
                        ranges = np.array(parts[2 : 2 + n], float)
                        ox, oy, oth = (float(v) for v in parts[2 + n + 3 : 2 + n + 6])
                        t = float(parts[2 + n + 6])
                        angles = -math.pi / 2 + np.arange(n) * (math.pi / n)
                        b.range_max = CARMEN_NO_RETURN_M
                        b.add(t, ranges, angles, (ox, oy, oth))
                    elif kind.startswith(("RAWLASER", "ROBOTLASER")):
                        saw_laser = True
                        start, fov, _res, rmax = (float(v) for v in parts[2:6])
                        n = int(parts[8])
                        ranges = np.array(parts[9 : 9 + n], float)
                        nr = int(parts[9 + n])
                        rest = parts[10 + n + nr :]
                        if len(ranges) != n or n <= 0 or len(rest) < 1:
                            raise ValueError(f"{n} ranges announced")
                        angles = start + np.arange(n) * (fov / max(n - 1, 1))
                        b.range_max = rmax if rmax > 0 else math.inf
                        if kind.startswith("ROBOTLASER"):
                            odo3 = (float(rest[3]), float(rest[4]), float(rest[5]))
                            b.add(float(rest[11]), ranges, angles, odo3)
                        else:
                            raw.append((float(rest[0]), ranges, angles, b.range_max))
                except (ValueError, IndexError):
                    b.skipped["malformed line"] += 1
    except (OSError, EOFError, lzma.LZMAError, tarfile.TarError, UnicodeDecodeError) as e:
        raise SlamInputError(f"{path}: cannot read it ({e}); is it a complete CARMEN log?") from None
    if raw:
        ts = np.asarray(odom_t)
        order = np.argsort(ts, kind="stable")
        ts, ps = ts[order], np.asarray(odom_p, float).reshape(-1, 3)[order]
        for t, ranges, angles, _ in raw:
            odo = _interp_pose(ts, ps, t)
            if odo is None:
                b.skipped["no odometry at its stamp"] += 1
                continue
            b.add(t, ranges, angles, odo)
    if not saw_laser:
        raise SlamInputError(f"{path}: no laser lines (FLASER, ROBOTLASER1, RAWLASER1..4); is it a CARMEN log?")
    return b.drive()


# ---------------------------------------------------------------- ROS bags


def _stamp(header: Any, fallback_ns: int) -> float:
    st = getattr(header, "stamp", None)
    if st is None:
        return fallback_ns * 1e-9
    t = float(st.sec) + 1e-9 * float(getattr(st, "nanosec", getattr(st, "nsec", 0)))
    return t if t > 0 else fallback_ns * 1e-9


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _bag_messages(path: pathlib.Path, topics: set[str]) -> Iterator[tuple[str, Any, int]]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, t_ns, raw in reader.messages(connections=conns):
            try:
                yield conn.topic, reader.deserialize(raw, conn.msgtype), t_ns
            except Exception:
                yield conn.topic, None, t_ns


def _scan_row(msg: Any, t_ns: int) -> tuple[float, np.ndarray, np.ndarray, float, float, str] | None:
    """A LaserScan message as (stamp s, ranges, angles rad, range_min, range_max, frame); None when its range
    count does not match its angles."""
    n = len(msg.ranges)
    inc = float(msg.angle_increment)
    span = float(msg.angle_max) - float(msg.angle_min)
    if n == 0 or not math.isfinite(inc) or inc == 0 or abs(span / inc + 1 - n) > 1.01:
        return None
    angles = float(msg.angle_min) + np.arange(n) * inc
    ranges = np.asarray(msg.ranges, float)
    return (
        _stamp(msg.header, t_ns),
        ranges,
        angles,
        float(msg.range_min),
        float(msg.range_max),
        str(msg.header.frame_id),
    )


def _transforms(msg: Any) -> list[tuple[str, str, Any, tuple[float, float, float]]]:
    """A TFMessage's planar transforms: (parent, child, header, (x, y, yaw))."""
    out = []
    for tr in msg.transforms:
        v, q = tr.transform.translation, tr.transform.rotation
        pose = (float(v.x), float(v.y), _yaw(q))
        out.append((tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"), tr.header, pose))
    return out


def _in_time_order(times: list[float], poses: list[tuple[float, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (s) and poses sorted by stamp (stable)."""
    ts = np.asarray(times)
    order = np.argsort(ts, kind="stable")
    return ts[order], np.asarray(poses, float)[order]


def read_bag(
    path: str | pathlib.Path, scan_topic: str = "/scan", odom_topic: str = "/odom", odom_frame: str = "odom"
) -> Drive:
    """A ROS 1 ``.bag`` or a rosbag2 folder: the LaserScans on ``scan_topic`` with the odometry pose at each scan's
    stamp, interpolated from ``odom_topic`` (nav_msgs/Odometry) or, without it, from ``/tf``'s
    ``odom_frame -> base`` transforms; the laser's mount from ``/tf_static`` when it has ``base -> laser``."""
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise SlamInputError("reading bags needs the rosbags package: pip install 'hybridnav[slam]'") from None
    from rosbags.highlevel import AnyReaderError

    path = pathlib.Path(path)
    if not path.exists():
        raise SlamInputError(f"{path}: no such bag")
    b = DriveBuilder(str(path))
    scans: list[tuple[float, np.ndarray, np.ndarray, float, float, str]] = []
    odo_t: list[float] = []
    odo_p: list[tuple[float, float, float]] = []
    tf_t: list[float] = []
    tf_p: list[tuple[float, float, float]] = []
    statics: dict[str, tuple[str, tuple[float, float, float]]] = {}
    malformed = Counter[str]()
    try:
        for topic, msg, t_ns in _bag_messages(path, {scan_topic, odom_topic, "/tf", "/tf_static"}):
            if msg is None:
                malformed[topic] += 1
                continue
            try:
                if topic == scan_topic:
                    row = _scan_row(msg, t_ns)
                    if row is None:
                        b.skipped["range count unlike its angles"] += 1
                    else:
                        scans.append(row)
                elif topic == odom_topic:
                    p = msg.pose.pose
                    odo_t.append(_stamp(msg.header, t_ns))
                    odo_p.append((float(p.position.x), float(p.position.y), _yaw(p.orientation)))
                else:
                    for parent, child, header, pose in _transforms(msg):
                        if topic == "/tf_static":
                            statics[child] = (parent, pose)
                        elif parent == odom_frame:
                            tf_t.append(_stamp(header, t_ns))
                            tf_p.append(pose)
            except (AttributeError, TypeError, ValueError):
                malformed[topic] += 1
    except (AnyReaderError, OSError, EOFError, KeyError, ValueError) as e:
        raise SlamInputError(f"{path}: cannot read the bag ({e or type(e).__name__}); is it complete?") from None
    except Exception as e:
        raise SlamInputError(f"{path}: the bag is corrupt ({type(e).__name__}: {e})") from None
    for topic, k in malformed.items():
        b.skipped[f"malformed {topic} message"] += k
    if not scans and b.skipped:
        why = ", ".join(f"{k}: {v}" for k, v in b.skipped.items())
        raise SlamInputError(f"{path}: no usable LaserScan on {scan_topic} (skipped: {why})")
    if not scans:
        raise SlamInputError(f"{path}: no sensor_msgs/LaserScan on {scan_topic} (give the topic with --scan-topic)")
    if not odo_t and not tf_t:
        raise SlamInputError(
            f"{path}: no odometry: nothing on {odom_topic} and no /tf {odom_frame} -> base "
            f"transforms (give the topic with --odom-topic)"
        )
    ts, ps = _in_time_order(odo_t, odo_p) if odo_t else _in_time_order(tf_t, tf_p)
    frame = scans[0][5].lstrip("/")
    if frame in statics:
        b.mount = statics[frame][1]  # type: ignore[attr-defined]
    b.range_min = max(0.0, scans[0][3])
    rmax = scans[0][4]
    b.range_max = rmax if math.isfinite(rmax) and rmax > 0 else math.inf
    for t, ranges, angles, _, _, _ in scans:
        odo = _interp_pose(ts, ps, t)
        if odo is None:
            b.skipped["no odometry at its stamp"] += 1
            continue
        b.add(t, ranges, angles, odo)
    d = b.drive()
    d.mount = getattr(b, "mount", (0.0, 0.0, 0.0))
    return d


def read_drive(
    path: str | pathlib.Path, scan_topic: str = "/scan", odom_topic: str = "/odom", kind: str | None = None
) -> Drive:
    """A CARMEN log (``kind`` "log") or a ROS bag ("bag"); None tells them apart by the path (a folder or
    ``.bag`` / ``.mcap`` / ``.db3``: a bag)."""
    p = pathlib.Path(path)
    if kind == "bag" or (kind is None and (p.is_dir() or p.suffix.lower() in (".bag", ".mcap", ".db3"))):
        return read_bag(p, scan_topic, odom_topic)
    return read_carmen(p)
