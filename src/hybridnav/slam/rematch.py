"""Every scan matched once more to the final map of all keyframes, for its own pose (the last step of a build):
from its keyframe's optimized pose and the odometry since, or the scan before's pose and the odometry since, the
two halves of the drive on two threads."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from typing import Protocol

import numpy as np

from hybridnav.geometry import between, compose
from hybridnav.slam.config import Keyframe, SlamConfig
from hybridnav.slam.logs import Drive
from hybridnav.slam.scan import Field, voxel_filter


class Mapper(Protocol):
    """What rematching reads and counts of a mapper (:class:`hybridnav.slam.mapper.Mapper`): its configuration,
    keyframes and their optimized poses (map frame), the current drive, its scan matcher and its counters."""

    cfg: SlamConfig
    keyframes: list[Keyframe]
    poses: np.ndarray
    drive_index: int
    #: the keyframes placed by global localization (their odometry chain to the keyframe before is broken)
    relocalized: set[int]
    counts: dict[str, int]
    timing: dict[str, float]

    def match(
        self, pts: np.ndarray, fld: Field, guess: np.ndarray, half_m: float, step_m: float, half_angle: float,
        angle_step: float, penalize: bool = True,
    ) -> tuple[np.ndarray, float]: ...  # fmt: skip


def rematch(mapper: Mapper, drive: Drive, fld: Field, scan_points: list[np.ndarray]) -> np.ndarray:
    """Every scan of the mapper's current drive matched to ``fld``, from its keyframe's pose and the odometry since
    (or the scan before's pose and the odometry since): the two halves of the drive on two threads."""
    t0 = time.perf_counter()
    mine = [(kf.scan, k) for k, kf in enumerate(mapper.keyframes) if kf.drive == mapper.drive_index]
    kf_scans = np.array([s for s, _ in mine])
    kf_ids = [k for _, k in mine]
    out = np.empty((len(scan_points), 3))
    n = len(scan_points)
    # the second half starts at a keyframe, so that it begins from that keyframe's pose as a drive would
    mid = int(kf_scans[min(len(kf_scans) - 1, int(np.searchsorted(kf_scans, n // 2)))]) if n > 200 else n

    with ThreadPoolExecutor(1, thread_name_prefix="hybridnav-rematch") as pool:
        later = pool.submit(_rematch_span, mapper, drive, fld, scan_points, kf_scans, kf_ids, mid, n, out)
        weak = _rematch_span(mapper, drive, fld, scan_points, kf_scans, kf_ids, 0, mid, out)
        weak += later.result()
    mapper.counts["rematch_weak"] += weak
    mapper.timing["rematch_s"] += time.perf_counter() - t0
    return out


def _rematch_span(
    mapper: Mapper,
    drive: Drive,
    fld: Field,
    scan_points: list[np.ndarray],
    kf_scans: np.ndarray,
    kf_ids: list[int],
    start: int,
    stop: int,
    out: np.ndarray,
) -> int:
    """:func:`rematch` of scans ``start:stop`` into ``out``; returns how many matched weakly."""
    c = mapper.cfg
    weak = 0
    prev: np.ndarray | None = None
    for i in range(start, stop):
        pts = scan_points[i]
        q = max(0, int(np.searchsorted(kf_scans, i, side="right")) - 1)
        k = kf_ids[q]
        guess = compose(mapper.poses[k], between(mapper.keyframes[k].odom, drive.odom[i]))
        if pts.shape[0] < c.min_points:
            out[i] = guess
            prev = None
            continue
        p = voxel_filter(pts, c.match_resolution_m)
        guesses = [guess]
        if q + 1 < len(kf_ids) and kf_ids[q + 1] in mapper.relocalized and kf_scans[q] != i:
            # between a keyframe and a relocalized one the robot was carried off somewhere: the odometry back from
            # the relocalized keyframe holds after that moment, the one from the keyframe before until it
            nxt = kf_ids[q + 1]
            guesses.append(compose(mapper.poses[nxt], between(mapper.keyframes[nxt].odom, drive.odom[i])))
        if prev is not None and kf_scans[q] != i:
            # the scan before's pose and the odometry since: where odometry slipped since the keyframe, this
            # guess still lies in the window
            seq = compose(prev, between(drive.odom[i - 1], drive.odom[i]))
            d = between(guess, seq)
            if max(abs(d[0]), abs(d[1])) > c.rematch_half_m / 2 or abs(d[2]) > c.rematch_half_angle_rad / 2:
                guesses.append(seq)
        best_pose, best_resp = guess, -1.0
        for g in guesses:
            half, half_a, step_a = c.rematch_half_m, c.rematch_half_angle_rad, c.rematch_angle_step_rad
            pose, resp = mapper.match(p, fld, g, half, c.match_resolution_m, half_a, step_a)
            if resp > best_resp:
                best_pose, best_resp = pose, resp
        pose, resp = best_pose, best_resp
        if resp < c.min_match_response:
            weak += 1
            pose = guess
            prev = None
        else:
            prev = pose
        out[i] = pose
    return weak
