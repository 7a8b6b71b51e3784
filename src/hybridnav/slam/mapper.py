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
from hybridnav.slam import kernels as K
from hybridnav.slam import ridge
from hybridnav.slam.graph import Constraint, PoseGraph
from hybridnav.slam.logs import Drive, SlamInputError
from hybridnav.types import wrap_angle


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
class LoopRecord:
    """One loop closure that passed both responses: keyframes ``i`` (the older) and ``j`` (the new one), their
    stamps (s), the coarse and fine responses, what became of it, and its residual in the final graph."""

    i: int
    j: int
    t_i: float
    t_j: float
    coarse: float
    fine: float
    #: "kept", "rejected" (the graph disagreed as it took it in) or "rejected_final" (after the final optimization)
    status: str = "kept"
    #: the measurement's disagreement with the final poses: translation (m), rotation (rad), whitened
    residual_m: float = 0.0
    residual_rad: float = 0.0
    residual_sigmas: float = 0.0
    #: the measurement: keyframe ``j``'s pose in keyframe ``i``'s frame (m, m, rad)
    z: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: its standard deviations along its principal axes (m), the larger (the axis the match pinned down least:
    #: a corridor's length) first, and that axis's direction in the measurement's frame (rad); 0: the loop sigmas
    spread: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def to_json(self) -> dict[str, Any]:
        return {
            "i": self.i, "j": self.j, "t_i": self.t_i, "t_j": self.t_j, "coarse": round(self.coarse, 4),
            "fine": round(self.fine, 4), "status": self.status, "residual_m": round(self.residual_m, 4),
            "residual_deg": round(math.degrees(self.residual_rad), 3),
            "residual_sigmas": round(self.residual_sigmas, 2), "z": [round(float(v), 5) for v in self.z],
            "sigma_along_m": round(self.spread[0], 4),
        }  # fmt: skip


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


def _reach(points: np.ndarray) -> float:
    """How far the farthest of ``points`` (sensor frame) is (m; 1 for none)."""
    return float(np.hypot(points[:, 0], points[:, 1]).max()) if points.shape[0] else 1.0


def _angle_step(res: float, reach: float) -> float:
    """The yaw step (rad) that moves a point ``reach`` (m) away by at most one cell of ``res`` (m)."""
    return max(math.acos(max(-1.0, 1.0 - res**2 / (2.0 * max(reach, 1.0) ** 2))), 1e-3)


_BNB_POOL: Any = None


def branch_and_bound_2(points: np.ndarray, pool: np.ndarray, fld: Field, guess: np.ndarray, half_cells: int,
                       half_angle: float, angle_step: float, min_score: float) -> np.ndarray:  # fmt: skip
    """:func:`kernels.branch_and_bound` (no exclusion) on two threads, each over every other yaw: the same
    optimum (the better of the two halves' exact bests; a tie goes to the even yaws)."""
    global _BNB_POOL
    if _BNB_POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _BNB_POOL = ThreadPoolExecutor(1, thread_name_prefix="hybridnav-bnb")
    na = int(round(half_angle / angle_step)) if angle_step > 0 else 0
    args = (points, pool, fld.ox, fld.oy, fld.res, float(guess[0]), float(guess[1]), float(guess[2]), half_cells,
            half_angle, angle_step, min_score, NO_EXCLUSION, 0.0, 0.0)  # fmt: skip
    odd = _BNB_POOL.submit(K.branch_and_bound_yaws, *args, 1, 2, 2 * na + 1)
    even = K.branch_and_bound_yaws(*args, 0, 2, 2 * na + 1)
    other = odd.result()
    out: np.ndarray = even if even[3] >= other[3] else other
    return out


#: no pose left out of a branch-and-bound search
NO_EXCLUSION = np.zeros((0, 3))


# ---------------------------------------------------------------- pose algebra


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``b`` given in frame ``a``, expressed in ``a``'s parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + b[2]
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(th)])


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``b`` in frame ``a``: inv(a) * b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    th = b[2] - a[2]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(th)])


def transform(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``points`` (n, 2) from the frame at ``pose`` to its parent frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        (pose[0] + c * points[:, 0] - s * points[:, 1], pose[1] + s * points[:, 0] + c * points[:, 1])
    )


def rotate(vectors: np.ndarray, yaw: float) -> np.ndarray:
    """``vectors`` (n, 2) rotated by ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack((c * vectors[:, 0] - s * vectors[:, 1], s * vectors[:, 0] + c * vectors[:, 1]))


def voxel_indices(points: np.ndarray, size: float) -> np.ndarray:
    """The indices (in order) of the first of ``points`` in each ``size`` x ``size`` cell."""
    if points.shape[0] == 0:
        return np.zeros(0, np.int64)
    keys = np.floor(points / size).astype(np.int64)
    _, idx = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return np.sort(idx)


def voxel_filter(points: np.ndarray, size: float) -> np.ndarray:
    """One point per ``size`` x ``size`` cell (the first), so that near walls do not outweigh far ones."""
    if points.shape[0] == 0:
        return points
    kept: np.ndarray = points[voxel_indices(points, size)]
    return kept


def adaptive_voxel_filter(points: np.ndarray, min_size: float, target: int, max_size: float = 1.0) -> np.ndarray:
    """``points`` thinned by the largest voxel between ``min_size`` and ``max_size`` (m) that keeps at least
    ``target`` of them (bisection on the size; Cartographer's adaptive voxel filter); ``target`` 0: by
    ``min_size``."""
    fine = voxel_filter(points, min_size)
    if target <= 0 or fine.shape[0] <= target:
        return fine
    coarse = voxel_filter(points, max_size)
    if coarse.shape[0] >= target:
        return coarse
    lo, hi = min_size, max_size
    kept = fine
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        trial = voxel_filter(points, mid)
        if trial.shape[0] >= target:
            lo, kept = mid, trial
        else:
            hi = mid
    return kept


def scan_normals(points: np.ndarray, max_gap_m: float) -> np.ndarray:
    """Unit normals (n, 2) of ``points`` in scan order, from the line through each point's neighbours closer than
    ``max_gap_m`` (one side when the other is far); zero where both are far."""
    n = points.shape[0]
    out = np.zeros((n, 2))
    if n < 2:
        return out
    d = np.hypot(*(points[1:] - points[:-1]).T)
    near_next = np.concatenate((d < max_gap_m, [False]))
    near_prev = np.concatenate(([False], d < max_gap_m))
    nxt = np.where(near_next[:, None], np.concatenate((points[1:], points[-1:])), points)
    prv = np.where(near_prev[:, None], np.concatenate((points[:1], points[:-1])), points)
    t = nxt - prv
    norm = np.hypot(t[:, 0], t[:, 1])
    ok = norm > 1e-9
    out[ok, 0] = -t[ok, 1] / norm[ok]
    out[ok, 1] = t[ok, 0] / norm[ok]
    return out


def densify_scan(
    points: np.ndarray, normals: np.ndarray, max_gap_m: float, step_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """``points`` (in scan order) with points added every ``step_m`` between neighbours closer than
    ``max_gap_m`` (the surface between two returns of one wall, so that a field smeared around them has no
    ripples between beams), and the normals: the given ones, and each added point's segment's."""
    if points.shape[0] < 2:
        return points, normals
    a, b = points[:-1], points[1:]
    gap = np.hypot(*(b - a).T)
    n = np.where(gap < max_gap_m, np.floor(gap / step_m).astype(np.int64), 0)
    if not n.any():
        return points, normals
    seg = np.repeat(np.arange(a.shape[0]), n)
    k = np.arange(seg.shape[0]) - np.repeat(np.cumsum(n) - n, n)
    t = (k + 1) / (n[seg] + 1)
    d = b[seg] - a[seg]
    extra = a[seg] + d * t[:, None]
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    extra_n = np.column_stack((-d[:, 1] / length, d[:, 0] / length))
    return np.concatenate((points, extra)), np.concatenate((normals, extra_n))


# ---------------------------------------------------------------- fields


@dataclass(frozen=True)
class Field:
    """A likelihood field: values (H, W) and the map-frame corner of cell (0, 0) (m) at ``res`` (m)."""

    values: np.ndarray
    ox: float
    oy: float
    res: float
    #: the points (map frame) and their unit normals that ICP refines against, and each cell's nearest point
    ref: np.ndarray | None = None
    normals: np.ndarray | None = None
    nearest: np.ndarray | None = None

    @staticmethod
    def of(
        points: np.ndarray,
        res: float,
        sigma: float,
        around: np.ndarray | None = None,
        reach: float = 0.0,
        normals: np.ndarray | None = None,
        box: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Field:
        """The field of ``points`` (map frame), over their extent (cut to ``reach`` around ``around``, or to
        ``box``: its lower and upper corner, m); with ``normals``, also what ICP needs."""
        pad = 3.0 * sigma + 2 * res
        lo = points.min(axis=0) - pad if points.size else np.zeros(2)
        hi = points.max(axis=0) + pad if points.size else np.ones(2)
        if around is not None:
            lo = np.maximum(lo, around[:2] - reach)
            hi = np.minimum(hi, around[:2] + reach)
        if box is not None:
            lo = np.maximum(lo, box[0])
            hi = np.minimum(hi, box[1])
        hi = np.maximum(hi, lo + res)
        ox, oy = math.floor(lo[0] / res) * res, math.floor(lo[1] / res) * res
        w = int(math.ceil((hi[0] - ox) / res)) + 1
        h = int(math.ceil((hi[1] - oy) / res)) + 1
        values, nearest = K.distance_field(points, ox, oy, res, h, w, sigma)
        if normals is None:
            return Field(values, ox, oy, res)
        return Field(values, ox, oy, res, points, normals, nearest)

    @staticmethod
    def of_keyframes(
        kfs: list[Keyframe],
        poses: list[np.ndarray],
        config: SlamConfig,
        res: float,
        sigma: float,
        around: np.ndarray | None = None,
        reach: float = 0.0,
        box: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Field:
        """The field of keyframes at ``poses``: smeared around their surfaces, with the surfaces' points and
        normals for ICP."""
        surfaces = [kf.surface(config) for kf in kfs]
        pts = np.concatenate([transform(sf[0], p) for sf, p in zip(surfaces, poses, strict=True)])
        nrm = np.concatenate([rotate(sf[1], p[2]) for sf, p in zip(surfaces, poses, strict=True)])
        if len(kfs) > 1:  # keyframes that saw the same wall: one of its points per half cell is enough
            keep = voxel_indices(pts, res / 2)
            pts, nrm = pts[keep], nrm[keep]
        return Field.of(pts, res, sigma, around, reach, nrm, box)


def search_box(
    points: np.ndarray, pose: np.ndarray, half_m: float, half_angle: float, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """The corners (m, map frame) of a box that holds ``points`` (sensor frame) at every pose within ``half_m``
    (x and y) and ``half_angle`` (rad) of ``pose``, widened by ``margin`` (m): the only part of a field that a
    search over those poses reads."""
    if points.shape[0] == 0:
        return pose[:2] - margin, pose[:2] + margin
    r = _reach(points)
    steps = max(2, int(math.ceil(half_angle / 0.1)))
    corners_lo, corners_hi = [], []
    for a in np.linspace(-half_angle, half_angle, 2 * steps + 1):
        q = transform(points, np.array([pose[0], pose[1], pose[2] + a]))
        corners_lo.append(q.min(axis=0))
        corners_hi.append(q.max(axis=0))
    # between two sampled yaws a point strays from the chord by at most r (1 - cos(step / 2))
    slack = r * (1.0 - math.cos(half_angle / steps / 2)) + half_m + margin
    return np.min(corners_lo, axis=0) - slack, np.max(corners_hi, axis=0) + slack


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
        reach = min(_reach(pts), c.max_range_m)
        res = c.loop_resolution_m
        h, w = fld.values.shape
        box = (np.array([fld.ox, fld.oy]), np.array([fld.ox + w * fld.res, fld.oy + h * fld.res]))
        coarse = Field.of(fld.ref, res, res, box=box)
        half_cells = int(round(c.wide_search_half_m / res))
        levels = max(1, int(math.ceil(math.log2(max(half_cells, 2)))) - 1)
        pool = K.max_pool_stack(coarse.values, levels)
        step = _angle_step(res, reach)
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
        reach = _reach(pts)
        angle_step = _angle_step(c.loop_resolution_m, reach)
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
        s_big, s_small, axis = found.spread if found.spread[0] > 0 else (c.loop_sigma_m, c.loop_sigma_m, 0.0)
        con = Constraint("loop", j, k, tuple(z), (s_big, s_small, c.loop_sigma_rad), c.huber, axis)  # type: ignore[arg-type]
        rec = LoopRecord(
            j, k, self.keyframes[j].t, self.keyframes[k].t, coarse, fine, z=con.z, spread=(s_big, s_small, axis)
        )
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
        c = self.cfg
        for rec in self.loop_records:
            if max(rec.i, rec.j) < len(self.poses):
                s_big, s_small, axis = rec.spread if rec.spread[0] > 0 else (c.loop_sigma_m, c.loop_sigma_m, 0.0)
                con = Constraint("loop", rec.i, rec.j, rec.z, (s_big, s_small, c.loop_sigma_rad), axis=axis)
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


#: a kept loop closure whose residual (whitened) is above this is strained: a warning says where
STRAINED_SIGMAS = 5.0
#: a map is doubtful when more than this share of its keyframes matched only weakly or needed the wide search
DOUBTFUL_WEAK_SHARE = 0.05


def doubt_summary(m: Mapper) -> dict[str, Any]:
    """What says a map may be wrong: the loop closures the graph disagreed with (left out), the largest residual
    of those kept, the share of keyframes whose match was weak or needed the wide search; and a warning per
    finding, saying where on the map (m, map frame) and when in the drive (s after its first scan)."""
    recs = m.loop_records
    t0 = min((kf.t for kf in m.keyframes), default=0.0)
    rejected = [r for r in recs if r.status != "kept"]
    kept = [r for r in recs if r.status == "kept"]
    n = max(len(m.keyframes), 1)
    weak = m.counts.get("weak_matches", 0)
    wide = m.counts.get("wide_kept", 0)
    warnings: list[str] = []
    groups: list[list[LoopRecord]] = []  # the rejected loops of one place (within 2 m of each other) together
    for r in rejected:
        if r.j >= len(m.poses):
            continue
        for g in groups:
            if math.hypot(*(m.poses[g[0].j, :2] - m.poses[r.j, :2])) <= 2.0:
                g.append(r)
                break
        else:
            groups.append([r])
    for g in groups:
        x, y = (float(v) for v in m.poses[g[0].j, :2])
        worst_m = max(r.residual_m for r in g)
        what = "a loop closure" if len(g) == 1 else f"{len(g)} loop closures"
        warnings.append(
            f"{what} at ({x:.1f}, {y:.1f}) m, joining the drive at {min(r.t_j for r in g) - t0:.0f}"
            f"-{max(r.t_j for r in g) - t0:.0f} s to its part at {g[0].t_i - t0:.0f} s, disagreed with the rest of "
            f"the graph by up to {worst_m:.2f} m and {'was' if len(g) == 1 else 'were'} left out: a place that looks "
            "like another (a corridor, twin rooms); check the map there"
        )
    worst = max(kept, key=lambda r: r.residual_sigmas, default=None)
    if worst is not None and worst.residual_sigmas > min(STRAINED_SIGMAS, m.cfg.loop_reject_sigmas):
        x, y = (float(v) for v in m.poses[worst.j, :2])
        warnings.append(
            f"the loop closure at ({x:.1f}, {y:.1f}) m (drive at {worst.t_j - t0:.0f} s) is kept but strained: "
            f"residual {worst.residual_m:.2f} m / {math.degrees(worst.residual_rad):.1f} deg"
        )
    if (weak + wide) / n > DOUBTFUL_WEAK_SHARE:
        warnings.append(
            f"{weak} keyframes matched weakly and {wide} needed the wide search ({100 * (weak + wide) / n:.0f} % of "
            f"{n}): the odometry slipped often or the laser saw little; check the map where it did"
        )
    return {
        "doubtful": bool(warnings),
        "loops_rejected": len(rejected),
        # kept loops whose match pinned the pose only across (a corridor): they bind nothing along it
        "loops_on_a_ridge": sum(1 for r in kept if r.spread[0] >= m.cfg.loop_window_m / 2),
        "largest_residual_m": round(max((r.residual_m for r in kept), default=0.0), 4),
        "largest_residual_deg": round(math.degrees(max((r.residual_rad for r in kept), default=0.0)), 3),
        "weak_match_share": round(weak / n, 4),
        "wide_search_share": round(wide / n, 4),
        "warnings": warnings,
    }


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
