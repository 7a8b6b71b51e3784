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
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np

from hybridnav.config import Fraction, NonNegative, Positive, Range, check_fields
from hybridnav.geometry import between, compose, transform
from hybridnav.slam import kernels as K
from hybridnav.slam import ridge
from hybridnav.slam.graph import Constraint, PoseGraph
from hybridnav.slam.logs import Drive, SlamInputError
from hybridnav.slam.loops import LoopRecord, doubt_summary
from hybridnav.slam.scan import (
    Field,
    adaptive_voxel_filter,
    branch_and_bound_2,
    densify_scan,
    farthest_return,
    scan_normals,
    search_box,
    voxel_filter,
    yaw_step,
)


@dataclass(frozen=True)
class SlamConfig:
    """The mapper's settings. The defaults are the anchors' published ones (slam_toolbox's
    ``mapper_params_online_async.yaml`` and Cartographer's ``trajectory_builder_2d.lua`` / ``pose_graph.lua``)
    where they carry over; docs/mapping.md says where each comes from."""

    #: the map's cell size (m)
    resolution_m: Annotated[float, Range(0.005, 1.0)] = 0.05
    #: returns beyond it are not used (slam_toolbox's max_laser_range) (m)
    max_range_m: Annotated[float, Range(0.5, 200.0)] = 20.0
    #: a keyframe after this much odometry travel (m) ...
    min_travel_m: NonNegative = 0.5
    #: ... or turn (rad)
    min_heading_rad: NonNegative = 0.5
    #: the keyframes a new one is matched to: the last ones ...
    buffer_size: Annotated[int, Range(1, 1000)] = 10
    #: ... within this distance of it (m)
    buffer_distance_m: Positive = 10.0
    #: the local and final matching fields' cell size (m)
    match_resolution_m: Annotated[float, Range(0.005, 0.5)] = 0.025
    #: their smear: the Gaussian's standard deviation around each return (m)
    match_smear_m: Annotated[float, Range(0.005, 1.0)] = 0.05
    #: neighbouring returns closer than this are joined by the surface between them in the fields (m)
    surface_gap_m: NonNegative = 0.25
    #: the correlative search: x and y up to this either way of the guess (m; slam_toolbox's 0.5 m space) ...
    search_half_m: NonNegative = 0.25
    #: ... in steps of (m)
    search_step_m: Annotated[float, Range(0.005, 1.0)] = 0.025
    #: ... and yaw up to this either way (rad) ...
    search_half_angle_rad: Annotated[float, Range(0.0, math.pi)] = 0.349
    #: ... in steps of (rad)
    search_angle_step_rad: Annotated[float, Range(1e-4, 1.0)] = 0.0349
    #: slam_toolbox's penalty for distance from the guess: variance (m^2), and the lowest factor it may reach
    distance_variance_penalty: NonNegative = 0.5
    minimum_distance_penalty: Fraction = 0.5
    #: the same for the angle (rad^2)
    angle_variance_penalty: NonNegative = 1.0
    minimum_angle_penalty: Fraction = 0.9
    #: a keyframe whose match responds below this keeps its odometry guess
    min_match_response: Fraction = 0.2
    #: odometry that slipped beyond the search window: a match that ends on the window's edge is searched again,
    #: by branch and bound, x and y up to this either way of the guess (m) ...
    wide_search_half_m: NonNegative = 1.0
    #: ... and yaw up to this either way (rad; Freiburg 079 slips 36 degrees between two keyframes); 0 turns it off
    wide_search_half_angle_rad: Annotated[float, Range(0.0, math.pi)] = 0.785
    #: ... (also when the window's match responds below this) ...
    wide_search_below: Fraction = 0.5
    #: ... and kept when it responds at least this much more than the window's match, and at least this much:
    #: more than a loop closure's fine response, as it places one scan over a wider space
    wide_search_gain: Fraction = 0.05
    wide_search_min_response: Fraction = 0.55
    #: a scan with fewer returns is not matched
    min_points: Annotated[int, Range(3, 100000)] = 20
    #: Gauss-Newton iterations of each refinement
    refine_iterations: Annotated[int, Range(0, 200)] = 20
    #: loop closure: candidates within this distance of the new keyframe (m; loop_search_maximum_distance)
    loop_search_distance_m: NonNegative = 3.0
    #: ... in chains of at least this many consecutive keyframes (loop_match_minimum_chain_size)
    loop_min_chain: Annotated[int, Range(1, 1000)] = 10
    #: the search window's side (m; loop_search_space_dimension)
    loop_window_m: Positive = 8.0
    #: and its yaw either way (rad; Cartographer's 30 degrees)
    loop_half_angle_rad: Annotated[float, Range(0.0, math.pi)] = 0.5236
    #: the loop search matches the new keyframe together with this many before it (their returns in its frame):
    #: a few metres of scans tell places apart where one scan of a corridor cannot
    loop_query_keyframes: Annotated[int, Range(1, 100)] = 5
    #: the coarse search's query is thinned by the largest voxel that keeps at least this many of its points
    #: (Cartographer's adaptive voxel filter; 0: one point per cell of the coarse field)
    loop_query_points: Annotated[int, Range(0, 100000)] = 500
    #: its field's cell size (m; loop_search_space_resolution)
    loop_resolution_m: Annotated[float, Range(0.01, 1.0)] = 0.05
    #: the coarse search's minimum response (loop_match_minimum_response_coarse) ...
    loop_min_response_coarse: Fraction = 0.35
    #: ... and the refined match's (loop_match_minimum_response_fine)
    loop_min_response_fine: Fraction = 0.45
    #: how firmly a loop closure's match pins the pose down: the poses within this of the best response, over
    #: ``loop_spread_half_m`` either way, weighted by response, give its constraint's spread along its principal
    #: axes (Karto's match covariance; 0: the loop sigmas alone). Along a corridor a match knows little; where
    #: those poses reach the edge of that square, nothing (half the loop window)
    loop_spread_drop: Fraction = 0.05
    loop_spread_half_m: NonNegative = 0.5
    #: a spread this many times longer along one axis than across is a ridge: the match says nothing along it
    loop_ridge_ratio: Annotated[float, Range(1.0, 1000.0)] = 3.0
    #: the standard deviations of a matched consecutive pair (m, rad)
    match_sigma_m: Positive = 0.03
    match_sigma_rad: Positive = 0.01
    #: of a pair whose match failed (odometry alone) (m, rad)
    odometry_sigma_m: Positive = 0.2
    odometry_sigma_rad: Positive = 0.1
    #: of a loop closure (m, rad), under Huber's loss with this threshold (whitened)
    loop_sigma_m: Positive = 0.05
    loop_sigma_rad: Positive = 0.02
    huber: NonNegative = 1.345
    #: a loop closure whose residual (whitened by its sigmas) stays above this once the graph has taken it in
    #: is one the rest of the graph disagrees with: it is taken out again (at once, and after the final
    #: optimization, worst first)
    loop_reject_sigmas: Positive = 10.0
    #: the final match of every scan: x and y up to this either way of its guess (m), yaw up to (rad)
    rematch_half_m: NonNegative = 0.1
    rematch_half_angle_rad: Annotated[float, Range(0.0, math.pi)] = 0.0873
    rematch_angle_step_rad: Annotated[float, Range(1e-4, 1.0)] = 0.0087
    #: the map's ray casting: the probabilities a hit and a miss stand for (Cartographer's 0.55 / 0.49)
    hit_probability: Annotated[float, Range(0.5, 0.999)] = 0.55
    miss_probability: Annotated[float, Range(0.001, 0.5)] = 0.49

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass
class Keyframe:
    """A scan kept in the graph: its index in the drive, stamp (s), odometry pose and returns (base frame, m)."""

    scan: int
    t: float
    odom: np.ndarray
    points: np.ndarray
    #: which drive it came from (0: the first; a continued map adds 1 per drive)
    drive: int = 0
    _surface: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def surface(self, config: SlamConfig) -> tuple[np.ndarray, np.ndarray]:
        """The returns with the wall between neighbouring returns filled in, and their unit normals (zero where
        a return has no close neighbour), base frame: what the fields are made of."""
        if self._surface is None:
            normals = scan_normals(self.points, config.surface_gap_m)
            self._surface = densify_scan(self.points, normals, config.surface_gap_m, config.match_smear_m / 2)
        return self._surface


@dataclass
class _LoopJob:
    """A keyframe's loop search, as taken from the mapper: its index, candidate chains, the poses then, its
    query's returns (its frame) and the chains' keyframes (in the chains' order)."""

    k: int
    chains: list[list[int]]
    poses: np.ndarray
    points: np.ndarray
    keyframes: list[Keyframe]


@dataclass
class _LoopFound:
    """A loop search's outcome: (older keyframe, measurement, coarse, fine response) of the first chain that passed,
    or None; the chains tried, the responses seen, the seconds it took."""

    job: _LoopJob
    found: tuple[int, np.ndarray, float, float] | None = None
    #: the found match's standard deviations along its principal axes (m, m) and the first axis's direction
    #: in the measurement's frame (rad)
    spread: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attempts: int = 0
    log: list[tuple[int, int, float, float]] = field(default_factory=list)
    seconds: float = 0.0


@dataclass
class SlamResult:
    """What :func:`build_map` made: keyframes and their optimized poses, the graph, every scan's pose."""

    config: SlamConfig
    keyframes: list[Keyframe]
    poses: np.ndarray  #: (k, 3) keyframe poses, map frame
    constraints: list[Constraint]
    scan_times: np.ndarray  #: (n,) the drive's scans' stamps (s)
    scan_poses: np.ndarray  #: (n, 3) every scan's pose, map frame
    scan_points: list[np.ndarray]  #: every scan's returns (base frame), for the map
    stats: dict[str, Any] = field(default_factory=dict)
    #: every scan's rays that returned nothing, as free-space ends (base frame; None: not kept), for the map
    scan_free: list[np.ndarray] | None = None
    #: every loop closure that passed the responses, kept or rejected
    loop_records: list[LoopRecord] = field(default_factory=list)

    @property
    def loops(self) -> list[Constraint]:
        return [c for c in self.constraints if c.kind == "loop"]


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
        self._pending_loop: _LoopFound | None = None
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
        """The pose of ``pts`` (base frame) on ``fld`` near ``guess``: correlative search, then Gauss-Newton.
        Returns the pose and the mean interpolated field value there."""
        half_cells = int(round(half_m / fld.res))
        step_cells = max(1, int(round(step_m / fld.res)))
        pen = self._penalties if penalize else np.zeros(4)
        best = K.correlative_search(
            pts,
            fld.values,
            fld.ox,
            fld.oy,
            fld.res,
            float(guess[0]),
            float(guess[1]),
            float(guess[2]),
            half_cells,
            step_cells,
            half_angle,
            angle_step,
            pen,
        )
        if fld.nearest is not None and fld.ref is not None and fld.normals is not None:
            out = K.icp_refine(
                pts,
                fld.ref,
                fld.normals,
                fld.nearest,
                fld.ox,
                fld.oy,
                fld.res,
                best[:3].copy(),
                self.cfg.refine_iterations,
                2.0 * fld.res + step_m,
                self.cfg.match_smear_m / 2,
            )
            out[3] = K.mean_value(pts, fld.values, fld.ox, fld.oy, fld.res, out[:3].copy())
        else:
            out = K.refine(pts, fld.values, fld.ox, fld.oy, fld.res, best[:3].copy(), self.cfg.refine_iterations)
        pose = out[:3].copy()
        # Gauss-Newton stays near its start: a step beyond the search cell means it left the basin
        if (
            math.hypot(pose[0] - best[0], pose[1] - best[1]) > 2 * step_m + fld.res
            or abs(pose[2] - best[2]) > 2 * angle_step
        ):
            return best[:3].copy(), float(K.mean_value(pts, fld.values, fld.ox, fld.oy, fld.res, best[:3].copy()))
        return pose, float(out[3])

    def _match_local(self, pts: np.ndarray, fld: Field | None, guess: np.ndarray) -> tuple[str, np.ndarray]:
        """A new keyframe's returns ``pts`` matched on the local field around ``guess`` (its window, then the wide
        search where the window's best is on its edge or weak): ("match", pose), or ("odometry", ``guess``) when
        nothing responds enough."""
        c = self.cfg
        if fld is None:
            return "odometry", guess
        half, step = c.search_half_m, c.search_step_m
        pose, resp = self.match(pts, fld, guess, half, step, c.search_half_angle_rad, c.search_angle_step_rad)
        if c.wide_search_half_angle_rad > 0 and (resp < c.wide_search_below or self._on_edge(pose, guess)):
            pose, resp = self._wide_match(pts, fld, guess, pose, resp)
        return ("match", pose) if resp >= c.min_match_response else ("odometry", guess)

    def _on_edge(self, pose: np.ndarray, guess: np.ndarray) -> bool:
        """Whether ``pose`` found by the local search lies on (or beyond) its window's edge around ``guess``: the
        best may lie outside, where odometry that slipped put the robot."""
        c = self.cfg
        d = between(guess, pose)
        edge_m = c.search_half_m - c.search_step_m * 0.5
        edge_rad = c.search_half_angle_rad - c.search_angle_step_rad * 0.5
        return bool(abs(d[0]) >= edge_m or abs(d[1]) >= edge_m or abs(d[2]) >= edge_rad)

    def _wide_match(
        self, pts: np.ndarray, fld: Field, guess: np.ndarray, pose: np.ndarray, resp: float
    ) -> tuple[np.ndarray, float]:
        """The local match searched again over the wide window around ``guess`` (branch and bound on a coarse
        field of the same surfaces, then refined on ``fld``); the better of it and (``pose``, ``resp``)."""
        c = self.cfg
        self.counts["wide_searches"] = self.counts.get("wide_searches", 0) + 1
        if fld.ref is None:
            return pose, resp
        reach = min(farthest_return(pts), c.max_range_m)
        res = c.loop_resolution_m
        h, w = fld.values.shape
        box = (np.array([fld.ox, fld.oy]), np.array([fld.ox + w * fld.res, fld.oy + h * fld.res]))
        coarse = Field.of(fld.ref, res, res, box=box)
        half_cells = int(round(c.wide_search_half_m / res))
        levels = max(1, int(math.ceil(math.log2(max(half_cells, 2)))) - 1)
        pool = K.max_pool_stack(coarse.values, levels)
        step = yaw_step(res, reach)
        query = adaptive_voxel_filter(pts, res, c.loop_query_points // 2)
        best = branch_and_bound_2(query, pool, coarse, guess, half_cells, c.wide_search_half_angle_rad, step, 0.0)
        if best[3] < 0:
            return pose, resp
        found, found_resp = self.match(pts, fld, best[:3], 2 * res, c.match_resolution_m, 2 * step, step, False)
        if found_resp >= max(resp + c.wide_search_gain, c.wide_search_min_response):
            self.counts["wide_kept"] = self.counts.get("wide_kept", 0) + 1
            return found, found_resp
        return pose, resp

    def _local_field(self, guess: np.ndarray, points: np.ndarray) -> Field | None:
        """The field of the recent keyframes near ``guess``, over the box that ``points`` (base frame) can touch
        from anywhere in the search windows."""
        c = self.cfg
        near: list[int] = []
        for k in range(len(self.keyframes) - 1, -1, -1):
            if len(near) >= c.buffer_size:
                break
            if math.hypot(*(self.poses[k, :2] - guess[:2])) <= c.buffer_distance_m:
                near.append(k)
        if not near or sum(self.keyframes[k].points.shape[0] for k in near) < c.min_points:
            return None
        margin = 3 * c.match_smear_m + 2 * c.match_resolution_m
        box = search_box(points, guess, c.search_half_m, c.search_half_angle_rad, margin)
        if c.wide_search_half_angle_rad > 0:  # the wider search reads the same field
            wide = search_box(points, guess, c.wide_search_half_m, c.wide_search_half_angle_rad, margin)
            box = (np.minimum(box[0], wide[0]), np.maximum(box[1], wide[1]))
        return Field.of_keyframes(
            [self.keyframes[k] for k in near],
            [self.poses[k] for k in near],
            c,
            c.match_resolution_m,
            c.match_smear_m,
            box=box,
        )

    def add_scan(
        self,
        t: float,
        scan_index: int,
        odom: np.ndarray,
        points: np.ndarray,
        start: np.ndarray | None = None,
        reject_weak: bool = False,
    ) -> bool:
        """Scan ``scan_index`` of the current drive (stamp ``t`` s, odometry pose, returns in the base frame).
        Returns True when it became a keyframe. ``start``: the first keyframe's map pose for a drive that
        continues a map (None: its odometry pose, for a new map). With ``reject_weak`` a would-be keyframe whose
        match is weak (the map around the odometry's guess does not explain the scan) is not added:
        ``last_rejected`` says so, and the next scans are matched from the last keyframe again (a live node's
        way of not building a wrong map while the robot is lost)."""
        self.last_rejected = False
        c = self.cfg
        if points.shape[0] < c.min_points:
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
            self._add_keyframe(kf, pose, cons)
            self._last_odom = odom.copy()
            self._last_kf = len(self.keyframes) - 1
            return True
        prev = self._last_kf
        guess = compose(self.poses[prev], between(self.keyframes[prev].odom, odom))
        t0 = time.perf_counter()
        fld = self._local_field(guess, kf.points)
        kind, pose = self._match_local(kf.points, fld, guess)
        if kind == "odometry" and reject_weak and fld is not None:
            self.counts["rejected"] = self.counts.get("rejected", 0) + 1
            self.last_rejected = True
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
        k = len(self.keyframes)
        self._add_keyframe(kf, pose, [Constraint(kind, prev, k, tuple(between(self.poses[prev], pose)), sig)])  # type: ignore[arg-type]
        self._last_odom = odom.copy()
        self._last_kf = k
        self.poses[k] = pose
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

    # -- loop closure
    def _candidate_chains(self, k: int) -> list[list[int]]:
        c = self.cfg
        d = np.hypot(*(self.poses[:k, :2] - self.poses[k, :2]).T)
        near = d <= c.loop_search_distance_m
        linked = {k}
        todo = [k]
        while todo:  # Karto's "near linked": reachable from k through the graph without leaving the circle
            a = todo.pop()
            for b in self.adjacency[a]:
                if b not in linked and b < k and near[b]:
                    linked.add(b)
                    todo.append(b)
        chains: list[list[int]] = []
        run: list[int] = []
        for j in range(k):
            if near[j] and j not in linked:
                run.append(j)
                continue
            if len(run) >= c.loop_min_chain:
                chains.append(run)
            run = []
        if len(run) >= c.loop_min_chain:
            chains.append(run)
        return sorted(chains, key=len, reverse=True)

    def _loop_job(self, k: int, chains: list[list[int]] | None = None) -> _LoopJob | None:
        """What the loop search of keyframe ``k`` needs, taken now (the main thread): its candidate chains (or
        ``chains``), the query (the keyframe with the ones before it, in its frame) and the poses as they are."""
        c = self.cfg
        chains = self._candidate_chains(k)[:3] if chains is None else chains
        if not chains:
            return None
        poses = self.poses.copy()
        pose = poses[k]
        first = max(0, k - c.loop_query_keyframes + 1)
        drive = self.keyframes[k].drive
        query = [
            transform(self.keyframes[q].points, between(pose, poses[q]))
            for q in range(first, k + 1)
            if self.keyframes[q].drive == drive
        ]
        pts = voxel_filter(np.concatenate(query), c.match_resolution_m)
        return _LoopJob(k, chains, poses, pts, [self.keyframes[j] for chain in chains for j in chain])

    def _search_loop(self, job: _LoopJob) -> _LoopFound:
        """The loop search of one keyframe (safe on a worker thread: it reads the job alone): the chains in turn,
        branch and bound on a coarse field, refined on the fine one; the first that passes both responses."""
        c = self.cfg
        t0 = time.perf_counter()
        out = _LoopFound(job)
        pose, pts = job.poses[job.k], job.points
        # the coarse search's query: thinned to about loop_query_points (Cartographer's adaptive voxel filter)
        coarse_pts = adaptive_voxel_filter(pts, c.loop_resolution_m, c.loop_query_points)
        reach = farthest_return(pts)
        angle_step = yaw_step(c.loop_resolution_m, reach)
        half_cells = int(round(c.loop_window_m / 2 / c.loop_resolution_m))
        levels = max(1, int(math.ceil(math.log2(max(half_cells, 2)))) - 1)
        kf = dict(zip([j for chain in job.chains for j in chain], job.keyframes, strict=True))
        for chain in job.chains:
            out.attempts += 1
            chain_pts = np.concatenate([transform(kf[j].surface(c)[0], job.poses[j]) for j in chain])
            box = search_box(coarse_pts, pose, c.loop_window_m / 2, c.loop_half_angle_rad, 3 * c.loop_resolution_m)
            coarse = Field.of(chain_pts, c.loop_resolution_m, c.loop_resolution_m, box=box)
            pool = K.max_pool_stack(coarse.values, levels)
            best = branch_and_bound_2(coarse_pts, pool, coarse, pose, half_cells, c.loop_half_angle_rad, angle_step,
                                      c.loop_min_response_coarse)  # fmt: skip
            if best[3] < c.loop_min_response_coarse:
                continue
            margin = 3 * c.match_smear_m + 2 * c.match_resolution_m
            box = search_box(pts, best, 2 * c.loop_resolution_m, 2 * angle_step, margin)
            fine = Field.of_keyframes(
                [kf[j] for j in chain], [job.poses[j] for j in chain], c, c.match_resolution_m, c.match_smear_m,
                box=box,
            )  # fmt: skip
            found, resp = self.match(
                pts, fine, best[:3], 2 * c.loop_resolution_m, c.match_resolution_m, angle_step * 2, angle_step,
                penalize=False,
            )  # fmt: skip
            out.log.append((job.k, chain[0], float(best[3]), resp))
            if resp < c.loop_min_response_fine:
                continue
            j = min(chain, key=lambda q: float(np.hypot(*(job.poses[q, :2] - found[:2]))))
            out.found = (j, between(job.poses[j], found), float(best[3]), resp)
            out.spread = self._spread(coarse_pts, coarse, found)
            break
        out.seconds = time.perf_counter() - t0
        return out

    def _spread(self, pts: np.ndarray, fld: Field, found: np.ndarray) -> tuple[float, float, float]:
        """A loop match's standard deviations along its principal axes (m), the larger first, with the first
        axis's direction in the frame of ``found`` (rad): :func:`ridge.match_spread` of ``pts`` (sensor frame)
        on ``fld`` around ``found``, plus ``loop_sigma_m`` in quadrature."""
        c = self.cfg
        half = int(round(c.loop_spread_half_m / fld.res))
        if c.loop_spread_drop <= 0 or half == 0:
            return c.loop_sigma_m, c.loop_sigma_m, 0.0
        grid = ridge.response_grid(pts, fld.values, fld.ox, fld.oy, fld.res, found, half)
        cov, inside = ridge.match_spread(grid, fld.res, c.loop_spread_drop)
        s_big, s_small, axis = ridge.principal_sigmas(cov, c.loop_sigma_m, float(found[2]))
        if not inside or s_big > c.loop_ridge_ratio * s_small:  # a ridge: the match says nothing along it
            s_big = max(s_big, c.loop_window_m / 2)
        return s_big, s_small, axis

    def _apply_loop(self, found: _LoopFound) -> bool:
        """A loop search's outcome into the graph (the main thread); True when the graph changed. A loop closure
        the graph cannot take in (its residual stays above ``loop_reject_sigmas``) is taken out again."""
        c = self.cfg
        k = found.job.k
        self.counts["loop_attempts"] += found.attempts
        self.loop_log.extend(found.log)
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
        if self._residual(con, self.poses)[2] > c.loop_reject_sigmas:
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
        job = self._loop_job(k)
        if job is not None:
            self._pending_loop = self._search_loop(job)

    def flush_loops(self) -> bool:
        """Put the last loop search's outcome into the graph; True when the graph changed."""
        found, self._pending_loop = self._pending_loop, None
        if found is None:
            return False
        changed = self._apply_loop(found)
        if changed:
            self._refresh_poses()
        return changed

    def _residual(self, con: Constraint, poses: np.ndarray) -> tuple[float, float, float]:
        """How far ``poses`` are from ``con``'s measurement: translation (m), rotation (rad), whitened norm."""
        e = between(between(poses[con.i], poses[con.j]), np.asarray(con.z))
        return math.hypot(e[0], e[1]), abs(float(e[2])), con.whitened(e)

    def _record_of(self, con: Constraint) -> LoopRecord | None:
        for rec in reversed(self.loop_records):
            if rec.i == con.i and rec.j == con.j and rec.status == "kept":
                return rec
        return None

    # -- the end
    def optimize(self, max_rejections: int = 20) -> None:
        """Levenberg-Marquardt over the whole graph, from iSAM2's estimate; then, while the worst loop closure's
        residual is above ``loop_reject_sigmas``, that loop is taken out and the graph solved again (at most
        ``max_rejections`` times). Every loop record gets its residual in the final graph."""
        t0 = time.perf_counter()
        self.poses = self.graph.optimize(self.graph.poses())
        for _ in range(max_rejections):
            loops = [(q, con) for q, con in enumerate(self.graph.constraints) if con.kind == "loop"]
            if not loops:
                break
            worst_q, worst = max(loops, key=lambda qc: self._residual(qc[1], self.poses)[2])
            if self._residual(worst, self.poses)[2] <= self.cfg.loop_reject_sigmas:
                break
            rec = self._record_of(worst)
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
                rec.residual_m, rec.residual_rad, rec.residual_sigmas = self._residual(con, self.poses)
        self.timing["solver_s"] += time.perf_counter() - t0

    def final_field(self) -> Field:
        c = self.cfg
        return Field.of_keyframes(self.keyframes, list(self.poses), c, c.match_resolution_m, c.match_smear_m)

    def rematch(self, drive: Drive, fld: Field, scan_points: list[np.ndarray]) -> np.ndarray:
        """Every scan of the current drive matched to ``fld``, from its keyframe's pose and the odometry since
        (or the scan before's pose and the odometry since): the two halves of the drive on two threads."""
        t0 = time.perf_counter()
        mine = [(kf.scan, k) for k, kf in enumerate(self.keyframes) if kf.drive == self.drive_index]
        kf_scans = np.array([s for s, _ in mine])
        kf_ids = [k for _, k in mine]
        out = np.empty((len(scan_points), 3))
        n = len(scan_points)
        # the second half starts at a keyframe, so that it begins from that keyframe's pose as a drive would
        mid = int(kf_scans[min(len(kf_scans) - 1, int(np.searchsorted(kf_scans, n // 2)))]) if n > 200 else n
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1, thread_name_prefix="hybridnav-rematch") as pool:
            later = pool.submit(self._rematch_span, drive, fld, scan_points, kf_scans, kf_ids, mid, n, out)
            weak = self._rematch_span(drive, fld, scan_points, kf_scans, kf_ids, 0, mid, out)
            weak += later.result()
        self.counts["rematch_weak"] += weak
        self.timing["rematch_s"] += time.perf_counter() - t0
        return out

    def _rematch_span(
        self,
        drive: Drive,
        fld: Field,
        scan_points: list[np.ndarray],
        kf_scans: np.ndarray,
        kf_ids: list[int],
        start: int,
        stop: int,
        out: np.ndarray,
    ) -> int:
        """:meth:`rematch` of scans ``start:stop`` into ``out``; returns how many matched weakly."""
        c = self.cfg
        weak = 0
        prev: np.ndarray | None = None
        for i in range(start, stop):
            pts = scan_points[i]
            q = max(0, int(np.searchsorted(kf_scans, i, side="right")) - 1)
            k = kf_ids[q]
            guess = compose(self.poses[k], between(self.keyframes[k].odom, drive.odom[i]))
            if pts.shape[0] < c.min_points:
                out[i] = guess
                prev = None
                continue
            p = voxel_filter(pts, c.match_resolution_m)
            guesses = [guess]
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
                pose, resp = self.match(p, fld, g, half, c.match_resolution_m, half_a, step_a)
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
    scan_poses = m.rematch(sub, fld, scan_points)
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
        "wide_searches": m.counts.get("wide_searches", 0),
        "wide_kept": m.counts.get("wide_kept", 0),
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
