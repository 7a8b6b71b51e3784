"""Graph SLAM from a recorded drive, as slam_toolbox (Karto) and Cartographer do it:

1. a keyframe every ``min_travel_m`` / ``min_heading_rad`` of odometry;
2. each keyframe matched to the recent keyframes (a correlative search around the odometry guess on their
   smeared likelihood field, with slam_toolbox's penalty for straying from the guess, then Gauss-Newton on the
   interpolated field);
3. loop closure: the keyframes near the new one that the graph does not already link to it (Karto's "near linked"
   scans), in chains of consecutive keyframes; a wide branch-and-bound search on a chain's field (Cartographer's
   fast correlative matcher), refined, and accepted above a minimum response;
4. the pose graph in gtsam (iSAM2 while it grows, Levenberg-Marquardt at the end, Huber on the loop closures);
5. every scan, keyframe or not, matched once more to the final map of all keyframes, for its own pose.

Poses are (x, y, yaw) of the robot's base in the map frame (m, rad); the map frame is the odometry frame of the
drive's first scan."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hybridnav.geometry import between, compose
from hybridnav.slam.closure import LoopFound, loop_job, search_loop
from hybridnav.slam.config import Keyframe, SlamConfig, SlamResult
from hybridnav.slam.graph import Constraint, PoseGraph
from hybridnav.slam.local import local_field, match_local, match_scan
from hybridnav.slam.logs import Drive, SlamInputError
from hybridnav.slam.loops import LoopRecord, doubt_summary, kept_record, residual
from hybridnav.slam.relocalize import GlobalField, Relocalization, relocalize
from hybridnav.slam.rematch import rematch
from hybridnav.slam.scan import (
    Field,
    voxel_filter,
)

# ---------------------------------------------------------------- the mapper


class Mapper:
    """Incremental graph SLAM over one or more drives: :meth:`add_scan` for each scan in order, then
    :meth:`finish`."""

    def __init__(self, config: SlamConfig, graph: PoseGraph | None = None) -> None:
        self.cfg = config
        self.graph = graph or PoseGraph()
        self.keyframes: list[Keyframe] = []
        self.poses = np.zeros((0, 3))
        self.adjacency: list[set[int]] = []
        self.drive_index = 0
        self._last_odom: np.ndarray | None = None
        self._last_kf = -1
        #: the last add_scan's would-be keyframe was rejected for a weak match (reject_weak)
        self.last_rejected = False
        self.timing = {"match_s": 0.0, "loop_s": 0.0, "solver_s": 0.0, "rematch_s": 0.0, "map_s": 0.0}
        self.counts = {"weak_matches": 0, "loop_attempts": 0, "loops": 0, "sparse_scans": 0, "rematch_weak": 0}
        #: (keyframe, chain start, coarse response, fine response) of each loop search that passed the coarse one
        self.loop_log: list[tuple[int, int, float, float]] = []
        #: each loop closure that passed both responses, kept or rejected
        self.loop_records: list[LoopRecord] = []
        #: (keyframe, chain start, coarse response, second peak's) of each loop match rejected as ambiguous
        self.loop_ambiguous: list[tuple[int, int, float, float]] = []
        self._pending_loop: LoopFound | None = None
        #: what the last add_scan's scan became (see add_scan)
        self.last_kind: str | None = None
        #: each global localization tried (slam/relocalize.py), in order
        self.relocalizations: list[dict[str, object]] = []
        #: the keyframes that global localization placed
        self.relocalized: set[int] = set()
        self._global = GlobalField()
        c = config
        self._penalties = np.array(
            [c.distance_variance_penalty, c.angle_variance_penalty, c.minimum_distance_penalty, c.minimum_angle_penalty]
        )

    # -- the graph
    def _add_keyframe(self, kf: Keyframe, pose: np.ndarray, constraints: list[Constraint]) -> int:
        k = self.graph.add_node(pose)
        for con in constraints:
            self.graph.add(con)
        self.graph.update()
        self.keyframes.append(kf)
        self.poses = np.vstack((self.poses, pose[None]))
        self.adjacency.append(set())
        for con in constraints:
            if con.kind != "prior":
                self.adjacency[con.i].add(con.j)
                self.adjacency[con.j].add(con.i)
        return k

    def _place(self, kf: Keyframe, pose: np.ndarray, constraints: list[Constraint], kind: str) -> int:
        """``kf`` into the graph at ``pose`` as the keyframe the next scans are matched from; its index."""
        k = len(self.keyframes)
        self._add_keyframe(kf, pose, constraints)
        self.poses[k] = pose
        self._last_odom, self._last_kf, self.last_kind = kf.odom.copy(), k, kind
        return k

    def _refresh_poses(self) -> None:
        t0 = time.perf_counter()
        self.poses = self.graph.poses()
        self.timing["solver_s"] += time.perf_counter() - t0

    # -- matching
    def match(
        self,
        pts: np.ndarray,
        fld: Field,
        guess: np.ndarray,
        half_m: float,
        step_m: float,
        half_angle: float,
        angle_step: float,
        penalize: bool = True,
    ) -> tuple[np.ndarray, float]:
        """:func:`~hybridnav.slam.local.match_scan` with this mapper's configuration and penalties."""
        return match_scan(self.cfg, self._penalties, pts, fld, guess, half_m, step_m, half_angle, angle_step, penalize)

    def add_scan(
        self,
        t: float,
        scan_index: int,
        odom: np.ndarray,
        points: np.ndarray,
        start: np.ndarray | None = None,
        reject_weak: bool = False,
        sparse_keyframes: bool = False,
        min_reject_points: int = 0,
    ) -> bool:
        """Scan ``scan_index`` of the current drive (stamp ``t`` s, odometry pose, returns in the base frame).
        Returns True when it became a keyframe. ``start``: the first keyframe's map pose for a drive that
        continues a map (None: its odometry pose, for a new map). With ``reject_weak`` a would-be keyframe whose
        match is weak (the map around the odometry's guess does not explain the scan) is not added:
        ``last_rejected`` says so, and the next scans are matched from the last keyframe again (a live node's
        way of not building a wrong map while the robot is lost). With ``sparse_keyframes`` a scan with fewer than
        ``min_points`` returns still becomes a keyframe where the odometry moved enough, placed by the odometry
        (an open hall beyond a short LiDAR's range: its rays without a return map free space); otherwise it is
        skipped. ``last_kind`` says what the scan became: "match", "odometry" (a weak match), "sparse",
        "rejected", or None (no keyframe). ``min_reject_points``: a weak match of a scan with fewer returns is
        kept (the odometry's guess) even with ``reject_weak``."""
        self.last_rejected = False
        self.last_kind = None
        c = self.cfg
        sparse = points.shape[0] < c.min_points
        if sparse and not sparse_keyframes:
            self.counts["sparse_scans"] += 1
            return False
        first = self._last_odom is None
        if not first:
            assert self._last_odom is not None
            d = between(self._last_odom, odom)
            if math.hypot(d[0], d[1]) < c.min_travel_m and abs(d[2]) < c.min_heading_rad:
                return False
        kf = Keyframe(scan_index, t, odom.copy(), voxel_filter(points, c.match_resolution_m), self.drive_index)
        if first:
            pose = odom.copy() if start is None else start.copy()
            cons = (
                [Constraint("prior", -1, len(self.keyframes), tuple(pose), (1e-3, 1e-3, 1e-4))]
                if not self.keyframes
                else []
            )  # type: ignore[arg-type]
            if self.keyframes:  # a continued map: the new drive hangs on the loop closures it finds
                cons = [Constraint("prior", -1, len(self.keyframes), tuple(pose), (0.5, 0.5, 0.2))]  # type: ignore[arg-type]
            self._place(kf, pose, cons, "match")
            return True
        prev = self._last_kf
        guess = compose(self.poses[prev], between(self.keyframes[prev].odom, odom))
        t0 = time.perf_counter()
        if sparse:
            kind, pose = "odometry", guess
            self.counts["sparse_keyframes"] = self.counts.get("sparse_keyframes", 0) + 1
        else:
            fld = local_field(c, self.keyframes, self.poses, guess, kf.points)
            kind, pose = match_local(c, kf.points, fld, guess, self.match, self.counts)
            if kind == "odometry" and reject_weak and fld is not None and points.shape[0] >= min_reject_points:
                self.counts["rejected"] = self.counts.get("rejected", 0) + 1
                self.last_rejected = True
                self.last_kind = "rejected"
                self.timing["match_s"] += time.perf_counter() - t0
                return False
            if kind == "odometry":
                self.counts["weak_matches"] += 1
        self.timing["match_s"] += time.perf_counter() - t0
        sig = (
            (c.match_sigma_m, c.match_sigma_m, c.match_sigma_rad)
            if kind == "match"
            else (c.odometry_sigma_m, c.odometry_sigma_m, c.odometry_sigma_rad)
        )
        con = Constraint(kind, prev, len(self.keyframes), tuple(between(self.poses[prev], pose)), sig)  # type: ignore[arg-type]
        k = self._place(kf, pose, [con], "sparse" if sparse else kind)
        # the previous keyframe's loop search enters the graph now; this one's starts
        self.flush_loops()
        self._submit_loop(k)
        return True

    def pose_now(self, odom: np.ndarray) -> np.ndarray:
        """The map pose of the robot at odometry pose ``odom`` of the current drive: the last keyframe's pose
        and the odometry since (the odometry itself before the first keyframe)."""
        if self._last_odom is None or not self.keyframes:
            return np.asarray(odom, float).copy()
        k = self._last_kf
        return compose(self.poses[k], between(self.keyframes[k].odom, np.asarray(odom, float)))

    # -- lost: global localization
    def relocalize(self, t: float, scan_index: int, odom: np.ndarray, points: np.ndarray) -> Relocalization:
        """Where the robot is on the whole map, from scan ``scan_index`` (stamp ``t`` s, odometry pose ``odom``,
        returns in the base frame) alone, when its odometry no longer says (a kidnap, a slip, a blank stretch):
        :func:`~hybridnav.slam.relocalize.relocalize`. A trusted answer becomes a keyframe, tied to the nearest
        keyframe of the map by a "relocalized" constraint in place of the odometry since the last keyframe; the
        next scans are matched from it."""
        t0 = time.perf_counter()
        self.flush_loops()
        pts = voxel_filter(points, self.cfg.match_resolution_m)
        found = relocalize(self.cfg, self.keyframes, self.poses, pts, self.match, self._global)
        self.timing["relocalize_s"] = self.timing.get("relocalize_s", 0.0) + time.perf_counter() - t0
        self.relocalizations.append({"t": round(t, 3), "scan": scan_index} | found.to_json())
        self.counts["relocalize_attempts"] = self.counts.get("relocalize_attempts", 0) + 1
        if not found.accepted:
            return found
        c = self.cfg
        pose = found.pose.copy()
        j = int(np.argmin(np.hypot(*(self.poses[:, :2] - pose[:2]).T)))
        kf = Keyframe(scan_index, t, np.asarray(odom, float).copy(), pts, self.drive_index)
        sig = (c.loop_sigma_m, c.loop_sigma_m, c.loop_sigma_rad)
        con = Constraint("relocalized", j, len(self.keyframes), tuple(between(self.poses[j], pose)), sig)  # type: ignore[arg-type]
        self.relocalized.add(self._place(kf, pose, [con], "relocalized"))
        self.counts["relocalized"] = self.counts.get("relocalized", 0) + 1
        return found

    # -- loop closure
    def _apply_loop(self, found: LoopFound) -> bool:
        """A loop search's outcome into the graph (the main thread); True when the graph changed. A loop closure
        the graph cannot take in (its residual stays above ``loop_reject_sigmas``) is taken out again."""
        c = self.cfg
        k = found.job.k
        self.counts["loop_attempts"] += found.attempts
        self.loop_log.extend(found.log)
        if found.ambiguous:
            self.counts["loops_ambiguous"] = self.counts.get("loops_ambiguous", 0) + len(found.ambiguous)
            self.loop_ambiguous.extend(found.ambiguous)
        self.timing["loop_s"] += found.seconds
        if found.found is None:
            return False
        j, z, coarse, fine = found.found
        rec = LoopRecord(j, k, self.keyframes[j].t, self.keyframes[k].t, coarse, fine, z=tuple(z), spread=found.spread)  # type: ignore[arg-type]
        con = rec.constraint(c.loop_sigma_rad, c.huber)
        self.loop_records.append(rec)
        t0 = time.perf_counter()
        index = self.graph.add(con)
        self.graph.update(extra_iterations=2)
        self.poses = self.graph.poses()
        if residual(con, self.poses)[2] > c.loop_reject_sigmas:
            # the rest of the graph disagrees (a corridor's twin, a room's): taken out again
            self.graph.remove(index)
            rec.status = "rejected"
            self.counts["loops_rejected"] = self.counts.get("loops_rejected", 0) + 1
        else:
            self.adjacency[j].add(k)
            self.adjacency[k].add(j)
            self.counts["loops"] += 1
        self.timing["solver_s"] += time.perf_counter() - t0
        return True

    def _submit_loop(self, k: int) -> None:
        """Search keyframe ``k``'s loop closures; the outcome enters the graph when the next keyframe is added
        (or at :meth:`flush_loops`)."""
        job = loop_job(self.cfg, self.poses, self.adjacency, self.keyframes, k)
        if job is not None:
            self._pending_loop = search_loop(self.cfg, job, self.match)

    def flush_loops(self) -> bool:
        """Put the last loop search's outcome into the graph; True when the graph changed."""
        found, self._pending_loop = self._pending_loop, None
        if found is None:
            return False
        changed = self._apply_loop(found)
        if changed:
            self._refresh_poses()
        return changed

    # -- the end
    def optimize(self, max_rejections: int = 20) -> None:
        """Levenberg-Marquardt over the whole graph, from iSAM2's estimate; then, while the worst loop closure's
        residual is above ``loop_reject_sigmas``, that loop is taken out and the graph solved again (at most
        ``max_rejections`` times). Every loop record gets its residual in the final graph."""
        t0 = time.perf_counter()
        self.poses = self.graph.optimize(self.graph.poses())
        if self.cfg.loop_gnc:
            judge_loops(self)
        for _ in range(max_rejections):
            loops = [(q, con) for q, con in enumerate(self.graph.constraints) if con.kind == "loop"]
            if not loops:
                break
            worst_q, worst = max(loops, key=lambda qc: residual(qc[1], self.poses)[2])
            if residual(worst, self.poses)[2] <= self.cfg.loop_reject_sigmas:
                break
            rec = kept_record(self.loop_records, worst)
            self.graph.remove(worst_q, iterations=0)
            self.adjacency[worst.i].discard(worst.j)
            self.adjacency[worst.j].discard(worst.i)
            self.counts["loops"] -= 1
            self.counts["loops_rejected"] = self.counts.get("loops_rejected", 0) + 1
            if rec is not None:
                rec.status = "rejected_final"
            self.poses = self.graph.optimize(self.poses)
        for rec in self.loop_records:
            if max(rec.i, rec.j) < len(self.poses):
                con = rec.constraint(self.cfg.loop_sigma_rad)
                rec.residual_m, rec.residual_rad, rec.residual_sigmas = residual(con, self.poses)
        self.timing["solver_s"] += time.perf_counter() - t0

    def final_field(self) -> Field:
        c = self.cfg
        return Field.of_keyframes(self.keyframes, list(self.poses), c, c.match_resolution_m, c.match_smear_m)


def judge_loops(m: Mapper) -> None:
    """The loop closures of ``m`` weighed by GNC (:meth:`PoseGraph.gnc_weights`) against the rest of the graph, the
    odometry and the scan matches known inliers: those below one half are left out ("downweighted") and the
    graph solved again without them."""
    loops = [q for q, con in enumerate(m.graph.constraints) if con.kind == "loop"]
    if not loops:
        return
    _, weights = m.graph.gnc_weights(m.poses, "loop", m.cfg.loop_gnc_sigmas)
    out = []
    for q in loops:
        con = m.graph.constraints[q]
        rec = kept_record(m.loop_records, con)
        if rec is not None:
            rec.weight = float(weights[q])
        if weights[q] < 0.5:
            out.append(q)
            if rec is not None:
                rec.status = "downweighted"
    for q in reversed(out):  # the later indices first: removing one shifts those after it
        con = m.graph.remove(q, iterations=0)
        m.adjacency[con.i].discard(con.j)
        m.adjacency[con.j].discard(con.i)
        m.counts["loops"] -= 1
    if out:
        m.counts["loops_downweighted"] = m.counts.get("loops_downweighted", 0) + len(out)
        m.poses = m.graph.optimize(m.poses)


Progress = Callable[[dict[str, Any]], None]


def build_map(
    drive: Drive,
    config: SlamConfig | None = None,
    progress: Progress | None = None,
    mapper: Mapper | None = None,
    start: np.ndarray | None = None,
    report_s: float = 1.0,
) -> SlamResult:
    """SLAM over ``drive``; ``mapper``: one that holds an earlier map to continue (its next drive), ``start``: this
    drive's first pose on it; ``progress`` is called every ``report_s`` seconds. Ctrl-C (KeyboardInterrupt) stops
    reading scans and finishes with those read: ``stats["interrupted"]`` says so."""
    cfg = config or (mapper.cfg if mapper else SlamConfig())
    m = mapper or Mapper(cfg)
    if mapper is not None:
        m.drive_index = max((kf.drive for kf in m.keyframes), default=-1) + 1
        m._last_odom = None
    n = len(drive)
    t_start = time.perf_counter()
    last_report = t_start
    interrupted = False
    scan_points: list[np.ndarray] = []
    try:
        for i in range(n):
            pts = drive.points(i, cfg.max_range_m)
            scan_points.append(pts)
            m.add_scan(float(drive.times[i]), i, drive.odom[i], pts, start)
            now = time.perf_counter()
            if progress is not None and (now - last_report >= report_s or i == n - 1):
                last_report = now
                rate = (i + 1) / max(now - t_start, 1e-9)
                progress(
                    {
                        "scans": i + 1,
                        "total": n,
                        "keyframes": len(m.keyframes),
                        "loops": m.counts["loops"],
                        "scans_per_s": rate,
                        "eta_s": (n - i - 1) / rate,
                    }
                )
    except KeyboardInterrupt:
        interrupted = True
    return finish_map(m, drive, scan_points, t_start, interrupted, progress)


def finish_map(
    m: Mapper,
    drive: Drive,
    scan_points: list[np.ndarray],
    t_start: float,
    interrupted: bool = False,
    progress: Progress | None = None,
) -> SlamResult:
    """The end of a drive: the whole graph optimized, every scan read so far (``scan_points``, the first ones of
    ``drive``) matched to the final field, and the result with its statistics (``t_start``: the
    ``time.perf_counter()`` the drive started at, for the rates)."""
    cfg = m.cfg
    n = len(drive)
    if not m.keyframes or len(scan_points) == 0 or not any(kf.drive == m.drive_index for kf in m.keyframes):
        raise SlamInputError(
            f"{drive.source}: no scan had {cfg.min_points} returns within {cfg.max_range_m} m; nothing to map"
        )
    sub = drive.slice(0, len(scan_points))
    if progress is not None:
        progress({"scans": len(scan_points), "total": n, "keyframes": len(m.keyframes), "loops": m.counts["loops"],
                  "stage": "optimizing the graph and matching every scan to the final map"})  # fmt: skip
    m.flush_loops()
    m.optimize()
    fld = m.final_field()
    scan_poses = rematch(m, sub, fld, scan_points)
    wall = time.perf_counter() - t_start
    span = float(sub.times.max() - sub.times.min()) if len(sub) > 1 else 0.0
    stats = {
        "scans": n,
        "scans_used": len(scan_points),
        "skipped": dict(drive.skipped),
        "bad_readings": drive.bad_readings,
        "out_of_order_stamps": drive.out_of_order,
        "keyframes": len(m.keyframes),
        "loop_closures": m.counts["loops"],
        "loop_attempts": m.counts["loop_attempts"],
        "weak_matches": m.counts["weak_matches"],
        "sparse_scans": m.counts["sparse_scans"],
        "rematch_weak": m.counts["rematch_weak"],
        "loops_rejected": m.counts.get("loops_rejected", 0),
        "loops_downweighted": m.counts.get("loops_downweighted", 0),
        "loops_ambiguous": [
            {"k": k, "chain": j, "t": round(m.keyframes[k].t, 3), "coarse": round(a, 4), "second": round(b, 4)}
            for k, j, a, b in m.loop_ambiguous
        ],
        "wide_searches": m.counts.get("wide_searches", 0),
        "wide_kept": m.counts.get("wide_kept", 0),
        "sparse_keyframes": m.counts.get("sparse_keyframes", 0),
        "relocalized": m.counts.get("relocalized", 0),
        "relocalizations": list(m.relocalizations),
        "interrupted": interrupted,
        "loops": [rec.to_json() | {"at": [round(float(v), 3) for v in m.poses[rec.j, :2]]} for rec in m.loop_records],
        "doubt": doubt_summary(m),
        "wall_s": wall,
        "ms_per_scan": 1e3 * wall / max(len(scan_points), 1),
        "drive_s": span,
        "real_time_factor": span / wall if wall > 0 else math.inf,
        "timing_s": dict(m.timing),
    }
    return SlamResult(
        cfg,
        m.keyframes,
        m.poses.copy(),
        list(m.graph.constraints),
        sub.times.copy(),
        scan_poses,
        scan_points,
        stats,
        loop_records=list(m.loop_records),
    )
