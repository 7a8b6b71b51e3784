"""An exploration's hold on where the robot is: each scan into the mapper, a weak match of a scan with enough
returns taken as lost track (the scan does not enter the map), and the whole map searched for the robot while it is
lost (global localization, :mod:`hybridnav.slam.relocalize`) until it is found or the search has failed for too
long."""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from hybridnav.explore.config import ExploreConfig

log = logging.getLogger(__name__)


class Tracking:
    """Lost or not, since when, and what happened (``events``: lost track, relocalized, with simulated times)."""

    def __init__(self, cfg: ExploreConfig, mapper: Any, slam_cfg: Any, sparse: bool) -> None:
        """``sparse``: scans with too few returns to match still make keyframes (placed by the odometry), as the
        explorer asks where rays without a return map free space."""
        self.cfg, self.mapper, self.slam_cfg, self.sparse = cfg, mapper, slam_cfg, sparse
        #: consecutive would-be keyframes matched to nothing
        self.lost = 0
        #: lost track since (simulated s); the scans before ``lost_scan`` are the map's; the last global search
        self.lost_since: float | None = None
        self.lost_scan = 0
        self.last_try = -math.inf
        self.n_relocalized = 0
        self.events: list[dict[str, Any]] = []
        #: where tracking was lost for good: the map holds the scans before this one
        self.cut: int | None = None

    def scan(self, t: float, i: int, odom: np.ndarray, pts: np.ndarray) -> tuple[str | None, bool]:
        """Scan ``i`` (stamp ``t`` s, odometry pose, returns in the base frame) into the mapper: (a reason to stop,
        whether tracking just came back)."""
        if not self.cfg.relocalize:
            return self._scan_without_relocalizing(t, i, odom, pts), False
        before = self.n_relocalized
        why = self._track(t, i, odom, pts)
        return why, self.n_relocalized > before

    def _scan_without_relocalizing(self, t: float, i: int, odom: np.ndarray, pts: np.ndarray) -> str | None:
        m = self.mapper
        weak = m.counts["weak_matches"]
        if m.add_scan(t, i, odom, pts):
            self.lost = self.lost + 1 if m.counts["weak_matches"] > weak else 0
        if self.lost < self.cfg.lost_keyframes:
            return None
        self.cut = lost_from(m, self.lost)
        return (
            f"SLAM lost track: {self.lost} keyframe(s) in a row matched nothing on the map around where the "
            f"odometry put them (at t = {t:.1f} s); the map holds the {self.cut} scans before"
        )

    def _track(self, t: float, i: int, odom: np.ndarray, pts: np.ndarray) -> str | None:
        """Scan ``i`` into the mapper, with the robot's tracking: a weak match of a scan with enough returns is
        lost track (not a keyframe: nothing wrong enters the map); lost, the whole map is searched for the robot
        every ``relocalize_every_s``; a reason to stop when that has failed for ``lost_timeout_s``."""
        cfg, m = self.cfg, self.mapper
        lost = self.lost_since is not None
        # while lost, every weak match is rejected, and no scan without returns is placed by the odometry
        m.add_scan(
            t,
            i,
            odom,
            pts,
            reject_weak=True,
            sparse_keyframes=self.sparse and not lost,
            min_reject_points=0 if lost else cfg.lost_min_points,
        )
        if m.last_kind == "rejected":
            self.lost += 1
            if not lost and self.lost >= cfg.lost_keyframes:
                # the scans since the last keyframe may already be wrong (carried off at any time after it)
                self.lost_since, self.last_try = t, -math.inf
                self.lost_scan = int(m.keyframes[-1].scan) + 1 if m.keyframes else 0
                self.events.append({"t": round(t, 2), "event": "lost track"})
                log.debug("t %.1f s: lost track (scan %d)", t, i)
        elif m.last_kind is not None:
            self.lost = 0
            if lost and m.last_kind == "match":
                self._found(t, "the local match came back")
        if self.lost_since is None:
            return None
        if len(pts) >= self.slam_cfg.min_points and t - self.last_try >= cfg.relocalize_every_s:
            self.last_try = t
            found = m.relocalize(t, i, odom, pts)
            if found.accepted:
                self._found(t, f"global localization (response {found.fine:.2f}, the next best {found.second:.2f})")
                return None
        if t - self.lost_since >= cfg.lost_timeout_s:
            self.cut = self.lost_scan
            return (
                f"SLAM lost track at t = {self.lost_since:.1f} s and did not find the robot on its map in "
                f"{cfg.lost_timeout_s:g} s of searching; the map holds the {self.cut} scans before"
            )
        return None

    def _found(self, t: float, how: str) -> None:
        """Tracking is back (the explorer chooses its goal again, from where the robot now is)."""
        assert self.lost_since is not None
        self.events.append(
            {"t": round(t, 2), "event": "relocalized", "how": how, "lost_s": round(t - self.lost_since, 2)}
        )
        log.debug("t %.1f s: relocalized by %s after %.1f s", t, how, t - self.lost_since)
        self.lost_since = None
        self.n_relocalized += 1


def mapped_again(cfg: Any, times: Any, odoms: list[np.ndarray], scan_points: list[np.ndarray]) -> Any:
    """A new mapper fed the scans (stamps s, odometry poses, returns in the base frame) again, in order."""
    from hybridnav.slam.mapper import Mapper

    mapper = Mapper(cfg)
    for j in range(len(scan_points)):
        mapper.add_scan(float(times[j]), j, odoms[j], scan_points[j])
    return mapper


def lost_from(mapper: Any, lost: int) -> int:
    """The number of scans up to the last keyframe SLAM placed (the ones since may already be wrong: the robot
    can have been carried off at any time after it)."""
    k = len(mapper.keyframes) - lost - 1
    return int(mapper.keyframes[k].scan) + 1 if k >= 0 else 0
