"""``hybridnav ros slam`` / ``hybridnav ros2 slam``: live mapping on a robot with the SLAM of ``slam build``.

In: ``scan_topic`` (``/scan``, sensor_msgs/LaserScan) and the odometry, from ``odom_topic`` (``/odom``,
nav_msgs/Odometry) or, with ``odom_source:=tf``, the ``odom_frame -> base_frame`` transform on ``/tf``. Out:
``map_topic`` (``/map``, nav_msgs/OccupancyGrid, latched / transient local) every ``map_update_interval`` s and
``map_frame -> odom_frame`` on ``/tf`` with every scan matched; the map and the graph written to ``out`` every
``save_every_s`` s and on shutdown (the final one optimized, every scan matched to it), each file atomically.
Stamps are the messages' own, so the node runs on a simulator's clock as on the wall clock (use_sim_time is
accepted and changes nothing).

Start-up: the node runs a synthetic drive through the matcher (:func:`warm_up`) before it subscribes, so that a
fresh install compiles its kernels then (once; cached after), not on the first scan while the robot
drives. A scan newer than the newest odometry waits up to ``odom_wait_s`` for the odometry of its instant.

Threads: the subscriptions only queue (scans wait ``queue_s`` of their stamps for a busy matcher, then the
oldest are dropped, so the map follows the robot in real time instead of falling behind); one thread matches scans
and publishes ``map -> odom``; another renders and publishes the map and saves it, from a snapshot of the graph
taken under the lock, so a large map never stalls the matching (the rendering kernels release the GIL). The node
keeps each scan's ranges (4 bytes a beam) and each keyframe's points, not every scan's points: those are computed
from the ranges when the map wants them (:class:`~hybridnav.node.slam_inputs.BuiltScans`).

Faults: a would-be keyframe whose scan matches nothing on the map around where the odometry puts it (the robot was
carried, the odometry jumped, the LiDAR is blocked) is not added to the map, and starts the *lost* clock; every
scan after it is matched again from the last good keyframe; once the clock has run ``lost_timeout_s`` (the node's
clock) without a good match, ``map -> odom`` is no longer published (a navigator then sees its pose go stale and
stops) until a scan matches again. A scan stream that stops publishes nothing more (the last transform
goes stale as well) and is logged; a malformed scan or odometry message is logged and dropped.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.geometry import between, compose
from hybridnav.node.slam_inputs import BuiltScans, Odometry
from hybridnav.types import LaserScan, Pose2D

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SlamNodeParams:
    """The SLAM node's parameters (``_name:=`` on ROS 1, ``-p name:=`` on ROS 2)."""

    #: sensor_msgs/LaserScan in
    scan_topic: str = "/scan"
    #: nav_msgs/Odometry in (odom_source odom)
    odom_topic: str = "/odom"
    #: "odom": the odometry from odom_topic; "tf": the odom_frame -> base_frame transform on /tf
    odom_source: str = "odom"
    #: the odometry's frame: the child of map -> odom_frame, the parent on /tf with odom_source tf
    odom_frame: str = "odom"
    #: the robot's frame on /tf (odom_source tf)
    base_frame: str = "base_footprint"
    #: nav_msgs/OccupancyGrid out (latched / transient local)
    map_topic: str = "/map"
    #: the map's frame (the parent of map -> odom on /tf)
    map_frame: str = "map"
    #: the map is rendered and published every (s, wall clock)
    map_update_interval: float = 5.0
    #: the folder the map and graph are written to (map.yaml, map.pgm, graph.npz, slam.json); "": none
    out: str = ""
    #: the map and graph are saved there every (s; 0: only on shutdown)
    save_every_s: float = 30.0
    #: map -> odom is no longer published once matching has failed this long (s, node clock)
    lost_timeout_s: float = 2.0
    #: while no scan matches the map (a kidnap, a slip), search the whole map for the robot every this many seconds
    #: of scan stamps (global localization, slam/relocalize.py) and go on from where it is found; 0: never
    relocalize_every_s: float = 1.0
    #: a scan newer than the newest odometry waits this long (s, wall clock) for odometry at or after its stamp
    #: (a simulator or driver may publish the scan first); then the newest odometry within 0.2 s is used
    odom_wait_s: float = 0.5
    #: the robot profile whose LiDAR mount places the scans ("": the TurtleBot3 Burger's)
    robot: str = ""
    #: returns beyond this are not mapped (m; 0: the scans' range_max, at most 20 m)
    max_range_m: float = 0.0
    #: a ray that returns nothing marks free space to this fraction of range_max (0: off)
    missing_ray_fraction: float = 0.9
    #: scans wait this long (s of their stamps) for the matcher when it is busy (a loop closure); older ones
    #: are dropped, counted as dropped_late, so that the map follows the robot instead of falling behind
    queue_s: float = 1.5
    #: the node's figures (JSON: counts, match and render times, the last map's render time) go out on
    #: stats_topic with each map publication, at most this often (s; 0: never)
    stats_period_s: float = 0.0
    #: std_msgs/String out: the figures
    stats_topic: str = "~stats"

    def __post_init__(self) -> None:
        if self.odom_source not in ("odom", "tf"):
            raise ConfigError(f"parameter odom_source must be odom or tf, got {self.odom_source!r}")
        for name in ("map_update_interval", "lost_timeout_s", "queue_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"parameter {name} must be a finite number > 0 (s), got {v}")
        if not (math.isfinite(self.odom_wait_s) and self.odom_wait_s >= 0):
            raise ConfigError(f"parameter odom_wait_s must be a finite number >= 0 (s), got {self.odom_wait_s}")
        if not (math.isfinite(self.save_every_s) and self.save_every_s >= 0):
            raise ConfigError(f"parameter save_every_s must be >= 0 (s; 0: on shutdown only), got {self.save_every_s}")
        if not (0.0 <= self.missing_ray_fraction <= 1.0) or not (0.0 <= self.max_range_m <= 200.0):
            raise ConfigError("parameters: missing_ray_fraction must be in [0, 1] and max_range_m in [0, 200] m")


def _room_ranges(x: float, y: float, heading: float, angles: np.ndarray, hx: float, hy: float) -> np.ndarray:
    """Ranges (m) from (x, y) inside the room |x| <= ``hx``, |y| <= ``hy`` along ``heading + angles``."""
    a = heading + angles
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 1e-9, (hx - x) / c, np.where(c < -1e-9, (-hx - x) / c, np.inf))
        ty = np.where(s > 1e-9, (hy - y) / s, np.where(s < -1e-9, (-hy - y) / s, np.inf))
    out: np.ndarray = np.minimum(tx, ty)
    return out


def warm_up(params: SlamNodeParams) -> dict[str, Any]:
    """Compile the SLAM kernels before the first real scan: a lap and a bit round an ellipse (5 m x 1 m) in a
    synthetic 14 m x 4 m room, through a throwaway core (matching, a loop-closure search when the lap closes, the
    map's rendering, the final optimization). Returns the seconds it took and the mapper's counts. Without it the
    first scan of a fresh install stalls the matcher for 10 s or more while the robot drives on, and the map has
    a hole where it drove (numba caches the kernels after one run)."""
    from hybridnav.slam.mapper import finish_map
    from hybridnav.slam.output import render_result

    t0 = time.perf_counter()
    core = SlamCore(replace(params, out="", odom_wait_s=0.0), lambda g, t: None, lambda p, t: None)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    for k in range(150):
        th = 2 * math.pi * k / 120
        x, y = 5.0 * math.cos(th), math.sin(th)
        heading = math.atan2(math.cos(th), -5.0 * math.sin(th))
        core.on_odom(Pose2D(x, y, heading), 0.2 * k)
        core.process(LaserScan(_room_ranges(x, y, heading, angles, 7.0, 2.0), angles, 0.12, 3.5), 0.2 * k)
    core.publish_now()
    assert core.mapper is not None
    render_result(finish_map(core.mapper, core.builder.drive(min_scans=1), list(core.scan_points), t0))
    return {"s": time.perf_counter() - t0, **core.mapper.counts}


class SlamCore:
    """The node's logic without a ROS library: feed it scans and odometry, it publishes through the callables.

    ``publish_map(grid, stamp)`` gets a :class:`~hybridnav.slam.output.GridMap`; ``publish_tf(map_to_odom,
    stamp)`` a :class:`~hybridnav.types.Pose2D` (map frame -> odom frame); stamps are the node's clock (s)."""

    def __init__(
        self,
        params: SlamNodeParams,
        publish_map: Callable[[Any, float], None],
        publish_tf: Callable[[Pose2D, float], None],
        publish_stats: Callable[[str], None] | None = None,
    ) -> None:
        from hybridnav.robot import RobotConfig, robot_profile
        from hybridnav.slam.logs import DriveBuilder

        self.params = params
        self.publish_map, self.publish_tf, self.publish_stats = publish_map, publish_tf, publish_stats
        self._live: Any = None  # the incremental map render, made with the first map
        self._last_stats = -1e9
        robot = robot_profile(params.robot) if params.robot else RobotConfig()
        self.mount = (float(robot.lidar.mount_x_m), float(robot.lidar.mount_y_m))
        self.mapper: Any = None
        self.builder = DriveBuilder("a live ROS session")
        #: each scan's returns and no-return rays (base frame), computed from the drive's ranges when asked
        self.scans = BuiltScans(self.builder, self.mount)
        self.scan_points: Sequence[np.ndarray] = self.scans.points
        self.free: Sequence[np.ndarray] = self.scans.free
        self.odometry = Odometry()
        self._scans: deque[tuple[LaserScan, float]] = deque(maxlen=500)
        self._lock = threading.Lock()  # the mapper, the drive and the lists above
        self._wake = threading.Condition()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.map_to_odom: Pose2D | None = None
        self.lost_since: float | None = None
        self.tracking = True
        self.last_scan_wall = 0.0
        self.counts = {"scans": 0, "dropped_late": 0, "no_odometry": 0, "keyframes": 0, "weak": 0, "maps": 0,
                       "saves": 0, "tf": 0, "odom_late": 0, "out_of_order": 0, "unlike_the_first": 0,
                       "relocalize_attempts": 0, "relocalized": 0}  # fmt: skip
        self.last_relocalize = -math.inf
        self.match_s: list[float] = []
        self.render_s: list[float] = []
        self.error: str | None = None

    # ---- inputs (any thread)
    def on_scan(self, scan: LaserScan, stamp: float) -> None:
        """A scan taken at ``stamp`` (node clock, s); queued for the matcher, which drops (and counts) the queued
        ones taken more than ``queue_s`` before it."""
        with self._wake:
            q = self._scans
            if len(q) == q.maxlen:
                self.counts["dropped_late"] += 1
            q.append((scan, stamp))
            while len(q) > 1 and q[0][1] < stamp - self.params.queue_s:
                q.popleft()
                self.counts["dropped_late"] += 1
            self.last_scan_wall = time.monotonic()
            self._wake.notify()

    def on_odom(self, pose: Pose2D, stamp: float) -> None:
        """The odometry pose (odom frame) at ``stamp`` (node clock, s)."""
        self.odometry.add(pose, stamp)

    def wait_odom(self, t: float, timeout_s: float) -> bool:
        """:meth:`~hybridnav.node.slam_inputs.Odometry.wait` (given up when the node stops)."""
        return self.odometry.wait(t, timeout_s, self._stop)

    def odom_at(self, t: float) -> np.ndarray | None:
        """:meth:`~hybridnav.node.slam_inputs.Odometry.at`."""
        return self.odometry.at(t)

    # ---- threads
    def start(self) -> None:
        for name, fn in (("hybridnav-slam-match", self._match_loop), ("hybridnav-slam-map", self._map_loop)):
            th = threading.Thread(target=fn, name=name, daemon=True)
            th.start()
            self._threads.append(th)

    def _match_loop(self) -> None:
        while not self._stop.is_set():
            with self._wake:
                while not self._scans and not self._stop.is_set():
                    self._wake.wait(0.2)
                if self._stop.is_set():
                    return
                scan, stamp = self._scans.popleft()
            try:
                self.process(scan, stamp)
            except Exception as e:  # the node keeps mapping; the error is said once
                if self.error is None:
                    log.exception("hybridnav slam: a scan could not be processed")
                self.error = f"{type(e).__name__}: {e}"

    def process(self, scan: LaserScan, stamp: float) -> None:
        """Match one scan (the matcher thread; tests call it directly) and publish map -> odom."""
        from hybridnav.slam.config import SlamConfig
        from hybridnav.slam.mapper import Mapper

        if not self.wait_odom(stamp, self.params.odom_wait_s):
            self.counts["odom_late"] += 1
        odom = self.odom_at(stamp)
        if odom is None:
            self.counts["no_odometry"] += 1
            return
        ranges = np.asarray(scan.ranges, float)
        angles = np.asarray(scan.angles, float)
        hi = self.params.max_range_m or min(float(scan.range_max), 20.0)
        t0 = time.perf_counter()
        with self._lock:
            if self.mapper is None:
                self.mapper = Mapper(SlamConfig(max_range_m=max(hi, 0.5)))
                self.builder.range_max, self.builder.range_min = float(scan.range_max), float(scan.range_min)
                self.scans.hi = hi
                self.scans.length = self.params.missing_ray_fraction * min(float(scan.range_max), hi)
            if self.builder.times and stamp <= self.builder.times[-1]:
                self.counts["out_of_order"] += 1
                return  # a repeated or older stamp: nothing new
            i = len(self.builder.times)
            self.builder.add(stamp, ranges, angles, (float(odom[0]), float(odom[1]), float(odom[2])))
            if len(self.builder.times) != i + 1:
                self.counts["unlike_the_first"] += 1  # another beam count or angles, a non-finite stamp
                return
            pts = self.scans.points[i]
            # a keyframe that matches nothing is not added (the map stays right); the next scans try again
            if self.mapper.add_scan(stamp, i, odom, pts, reject_weak=True):
                self.counts["keyframes"] += 1
                self.lost_since = None
            elif self.mapper.last_rejected:
                self.counts["weak"] += 1
                self.lost_since = stamp if self.lost_since is None else self.lost_since
            self._relocalize(stamp, i, odom, pts)
            est = self.mapper.pose_now(odom)
        self.counts["scans"] += 1
        self.match_s.append(time.perf_counter() - t0)
        m = compose(est, between(odom, np.zeros(3)))  # map -> odom = est o odom^-1
        self.map_to_odom = Pose2D(float(m[0]), float(m[1]), float(m[2]))
        since = self.lost_since
        lost = since is not None and stamp - since > self.params.lost_timeout_s
        if lost and self.tracking and since is not None:
            log.warning("hybridnav slam: no scan has matched the map for %.1f s (since t = %.1f s): not publishing "
                        "%s -> %s until one does", stamp - since, since,
                        self.params.map_frame, self.params.odom_frame)  # fmt: skip
        elif not lost and not self.tracking:
            log.warning("hybridnav slam: matching again; publishing %s -> %s", self.params.map_frame,
                        self.params.odom_frame)  # fmt: skip
        self.tracking = not lost
        if self.tracking:
            self.publish_tf(self.map_to_odom, stamp)
            self.counts["tf"] += 1

    def _relocalize(self, stamp: float, i: int, odom: np.ndarray, pts: np.ndarray) -> None:
        """Lost (no scan has matched since ``lost_since``): the whole map searched for the robot, at most every
        ``relocalize_every_s``; found, the next scans match from there (called with the lock held)."""
        every = self.params.relocalize_every_s
        if self.lost_since is None or every <= 0 or stamp - self.last_relocalize < every or self.mapper is None:
            return
        self.last_relocalize = stamp
        self.counts["relocalize_attempts"] += 1
        found = self.mapper.relocalize(stamp, i, odom, pts)
        if found.accepted:
            self.counts["relocalized"] += 1
            self.counts["keyframes"] += 1
            log.warning("hybridnav slam: lost for %.1f s, found again on the map at (%.2f, %.2f) by a global search "
                        "(response %.2f, the next best %.2f)", stamp - self.lost_since, found.pose[0], found.pose[1],
                        found.fine, found.second)  # fmt: skip
            self.lost_since = None

    def snapshot(self) -> Any:
        """The graph so far as a result (keyframes and their poses; the scans of the keyframes), for a map."""
        from hybridnav.slam.config import SlamResult

        with self._lock:
            m = self.mapper
            if m is None or not m.keyframes:
                return None
            kfs = list(m.keyframes)
            poses = m.poses.copy()
            cons = list(m.graph.constraints)
            free = [self.scans.kept_free(kf.scan) for kf in kfs]
        times = np.array([kf.t for kf in kfs])
        stats = {"keyframes": len(kfs), "live": True, "counts": dict(self.counts)}
        recs = list(m.loop_records)
        return SlamResult(m.cfg, kfs, poses, cons, times, poses, [kf.points for kf in kfs], stats, free, recs)

    def _map_loop(self) -> None:
        p = self.params
        last_save = time.monotonic()
        warned_scan = False
        while not self._stop.wait(p.map_update_interval):
            if self.last_scan_wall and time.monotonic() - self.last_scan_wall > max(2.0, p.lost_timeout_s):
                if not warned_scan:
                    log.warning("hybridnav slam: no scan for %.1f s; the map and map -> odom wait for scans",
                                time.monotonic() - self.last_scan_wall)  # fmt: skip
                    warned_scan = True
            else:
                warned_scan = False
            self.publish_now()
            self._stats()
            if p.out and p.save_every_s > 0 and time.monotonic() - last_save >= p.save_every_s:
                last_save = time.monotonic()
                self.save_snapshot()

    def publish_now(self) -> Any:
        """Render the map from a snapshot (incrementally: :class:`~hybridnav.slam.live_render.LiveRender`) and
        publish it; returns the grid (None before the first keyframe)."""
        from hybridnav.slam.live_render import LiveRender

        res = self.snapshot()
        if res is None:
            return None
        t0 = time.perf_counter()
        if self._live is None:
            self._live = LiveRender(res.config)
        grid = self._live.render(res.poses, [kf.points for kf in res.keyframes], res.scan_free)
        self.render_s.append(time.perf_counter() - t0)
        stamp = float(self.builder.times[-1]) if self.builder.times else 0.0
        self.publish_map(grid, stamp)
        self.counts["maps"] += 1
        return grid

    def _stats(self) -> None:
        """The figures on the stats topic, at most every ``stats_period_s``."""
        p = self.params
        due = p.stats_period_s > 0 and time.monotonic() - self._last_stats >= p.stats_period_s
        if self.publish_stats is None or not due:
            return
        self._last_stats = time.monotonic()
        with self._lock:
            counts = dict(self.counts)
            last = self.render_s[-1] if self.render_s else None
            match = self.match_s[-200:]
        report = {"counts": counts, "render_last_ms": None if last is None else 1e3 * last,
                  "render_max_ms": 1e3 * max(self.render_s) if self.render_s else None,
                  "match_median_ms": 1e3 * float(np.median(match)) if match else None}  # fmt: skip
        self.publish_stats(json.dumps(report))

    def save_snapshot(self) -> None:
        """Write the graph so far and its map to ``out`` (atomically, file by file)."""
        from hybridnav.slam.output import write_result

        res = self.snapshot()
        if res is not None:
            write_result(res, self.params.out, extra={"live": "a periodic save while mapping"})
            self.counts["saves"] += 1

    def shutdown(self) -> dict[str, Any]:
        """Stop the threads; write the final map (the graph optimized, every scan matched to it) to ``out``;
        returns its statistics (empty without a scan)."""
        self._stop.set()
        with self._wake:
            self._wake.notify_all()
        for th in self._threads:
            th.join(timeout=30.0)
        summary = self.summary()
        if not self.params.out or self.mapper is None or not self.mapper.keyframes:
            if self.params.out:
                log.warning("hybridnav slam: no keyframe was made (no scan with odometry); nothing written")
            return summary
        from hybridnav.slam.mapper import finish_map
        from hybridnav.slam.output import write_result

        with self._lock:
            drive = self.builder.drive(min_scans=1)
            drive.mount = (self.mount[0], self.mount[1], 0.0)
            result = finish_map(self.mapper, drive, list(self.scan_points), time.perf_counter())
            result.scan_free = list(self.free)
        write_result(result, self.params.out, extra={"live": summary})
        for w in result.stats["doubt"]["warnings"]:
            log.warning("hybridnav slam: %s", w)
        summary["doubt"] = result.stats["doubt"]
        return summary

    def summary(self) -> dict[str, Any]:
        from hybridnav.bench import timing_ms

        out: dict[str, Any] = {"counts": dict(self.counts), "error": self.error}
        if self.match_s:
            out["match_ms"] = timing_ms(self.match_s)
        if self.render_s:
            out["render_ms"] = timing_ms(self.render_s)
        return out
