"""SLAM's settings (:class:`SlamConfig`, Karto's and Cartographer's names where they have one), the keyframes the graph
keeps, and what a build makes (:class:`SlamResult`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np

from hybridnav.config import Fraction, NonNegative, Positive, Range, check_fields
from hybridnav.slam.graph import Constraint
from hybridnav.slam.loops import LoopRecord
from hybridnav.slam.scan import (
    densify_scan,
    scan_normals,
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
    #: global localization (a robot lost on its own map: slam/relocalize.py): trusted when the fine response reaches
    #: this, and the best coarse response more than ``relocalize_exclude_m`` away (m; another room, the next aisle)
    #: is at least ``relocalize_margin`` below the answer's
    relocalize_min_response: Fraction = 0.6
    relocalize_margin: Fraction = 0.1
    relocalize_exclude_m: Positive = 1.0
    #: ... and when no more than this share of the scan's rays would pass through surfaces the map holds there
    relocalize_max_through: Fraction = 0.05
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
    #: a loop match is ambiguous, and rejected, when a pose more than ``loop_ambiguity_m`` (x or y) from it
    #: responds within this of its coarse response (Karto's response-variance test, against a second peak one
    #: aisle away); 0 turns the test off
    loop_ambiguity_margin: Fraction = 0.03
    loop_ambiguity_m: Positive = 0.5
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
    #: the final optimization's judge of loop closures: graduated non-convexity (gtsam's GNC, truncated least
    #: squares) with every other constraint a known inlier; a loop it weighs below one half is left out
    #: ("downweighted"); a loop is an inlier to it up to a whitened residual of ``loop_gnc_sigmas``. Off: the
    #: residual test alone
    loop_gnc: bool = True
    loop_gnc_sigmas: Positive = 10.0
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
