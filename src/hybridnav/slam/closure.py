"""Loop closure's search, apart from the graph: the candidate chains of a keyframe (Karto's near-but-not-linked scans),
the job taken from the mapper, the branch-and-bound search and refinement (safe on a worker thread: it reads its job
alone), the match's spread."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hybridnav.geometry import between, transform
from hybridnav.slam import bnb, ridge
from hybridnav.slam.config import Keyframe, SlamConfig
from hybridnav.slam.scan import (
    Field,
    adaptive_voxel_filter,
    branch_and_bound_2,
    farthest_return,
    search_box,
    voxel_filter,
    yaw_step,
)


@dataclass
class LoopJob:
    """A keyframe's loop search, as taken from the mapper: its index, candidate chains, the poses then, its
    query's returns (its frame) and the chains' keyframes (in the chains' order)."""

    k: int
    chains: list[list[int]]
    poses: np.ndarray
    points: np.ndarray
    keyframes: list[Keyframe]


@dataclass
class LoopFound:
    """A loop search's outcome: (older keyframe, measurement, coarse, fine response) of the first chain that passed,
    or None; the chains tried, the responses seen, the seconds it took."""

    job: LoopJob
    found: tuple[int, np.ndarray, float, float] | None = None
    #: the found match's standard deviations along its principal axes (m, m) and the first axis's direction
    #: in the measurement's frame (rad)
    spread: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attempts: int = 0
    log: list[tuple[int, int, float, float]] = field(default_factory=list)
    #: (keyframe, chain start, coarse response, the best coarse response away from it) of each chain whose best
    #: match had a second peak as good (Karto's response-variance test: the next aisle, the twin room)
    ambiguous: list[tuple[int, int, float, float]] = field(default_factory=list)
    seconds: float = 0.0


#: the mapper's scan matcher: (points, field, guess, half window m, step m, half angle, angle step, penalize) ->
#: (pose, response)
Matcher = Callable[..., tuple[np.ndarray, float]]


def candidate_chains(cfg: SlamConfig, poses: np.ndarray, adjacency: list[set[int]], k: int) -> list[list[int]]:
    """Keyframe ``k``'s loop candidates: the keyframes within ``loop_search_distance_m`` that the graph does not
    reach from ``k`` inside that circle, in runs of at least ``loop_min_chain`` consecutive ones, longest first."""
    c = cfg
    d = np.hypot(*(poses[:k, :2] - poses[k, :2]).T)
    near = d <= c.loop_search_distance_m
    linked = {k}
    todo = [k]
    while todo:  # Karto's "near linked": reachable from k through the graph without leaving the circle
        a = todo.pop()
        for b in adjacency[a]:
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


def loop_job(
    cfg: SlamConfig, poses: np.ndarray, adjacency: list[set[int]], keyframes: list[Keyframe], k: int,
    chains: list[list[int]] | None = None,
) -> LoopJob | None:  # fmt: skip
    """What the loop search of keyframe ``k`` needs, taken from the mapper now (the main thread): its candidate
    chains (or ``chains``), the query (the keyframe with the ones before it, in its frame) and the poses as they
    are."""
    c = cfg
    chains = candidate_chains(cfg, poses, adjacency, k)[:3] if chains is None else chains
    if not chains:
        return None
    poses = poses.copy()
    pose = poses[k]
    first = max(0, k - c.loop_query_keyframes + 1)
    drive = keyframes[k].drive
    query = [
        transform(keyframes[q].points, between(pose, poses[q]))
        for q in range(first, k + 1)
        if keyframes[q].drive == drive
    ]
    pts = voxel_filter(np.concatenate(query), c.match_resolution_m)
    return LoopJob(k, chains, poses, pts, [keyframes[j] for chain in chains for j in chain])


def search_loop(cfg: SlamConfig, job: LoopJob, match: Matcher) -> LoopFound:
    """The loop search of one keyframe (safe on a worker thread: it reads the job alone): the chains in turn,
    branch and bound on a coarse field, refined on the fine one by ``match`` (the mapper's scan matcher); the first
    that passes both responses."""
    c = cfg
    t0 = time.perf_counter()
    out = LoopFound(job)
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
        pool = bnb.max_pool_stack(coarse.values, levels)
        best = branch_and_bound_2(coarse_pts, pool, coarse, pose, half_cells, c.loop_half_angle_rad, angle_step,
                                  c.loop_min_response_coarse)  # fmt: skip
        if best[3] < c.loop_min_response_coarse:
            continue
        if c.loop_ambiguity_margin > 0:  # a second peak away from the best, within the margin of it: rejected
            floor = float(best[3]) - c.loop_ambiguity_margin
            other = bnb.branch_and_bound(
                coarse_pts, pool, coarse.ox, coarse.oy, coarse.res, float(pose[0]), float(pose[1]), float(pose[2]),
                half_cells, c.loop_half_angle_rad, angle_step, floor, best[None, :3].copy(), c.loop_ambiguity_m, 4.0,
            )  # fmt: skip
            if other[3] >= floor:
                out.ambiguous.append((job.k, chain[0], float(best[3]), float(other[3])))
                continue
        margin = 3 * c.match_smear_m + 2 * c.match_resolution_m
        box = search_box(pts, best, 2 * c.loop_resolution_m, 2 * angle_step, margin)
        fine = Field.of_keyframes(
            [kf[j] for j in chain], [job.poses[j] for j in chain], c, c.match_resolution_m, c.match_smear_m,
            box=box,
        )  # fmt: skip
        found, resp = match(
            pts, fine, best[:3], 2 * c.loop_resolution_m, c.match_resolution_m, angle_step * 2, angle_step,
            penalize=False,
        )  # fmt: skip
        out.log.append((job.k, chain[0], float(best[3]), resp))
        if resp < c.loop_min_response_fine:
            continue
        j = min(chain, key=lambda q: float(np.hypot(*(job.poses[q, :2] - found[:2]))))
        out.found = (j, between(job.poses[j], found), float(best[3]), resp)
        out.spread = loop_spread(cfg, coarse_pts, coarse, found)
        break
    out.seconds = time.perf_counter() - t0
    return out


def loop_spread(cfg: SlamConfig, pts: np.ndarray, fld: Field, found: np.ndarray) -> tuple[float, float, float]:
    """A loop match's standard deviations along its principal axes (m), the larger first, with the first
    axis's direction in the frame of ``found`` (rad): :func:`ridge.match_spread` of ``pts`` (sensor frame)
    on ``fld`` around ``found``, plus ``loop_sigma_m`` in quadrature."""
    c = cfg
    half = int(round(c.loop_spread_half_m / fld.res))
    if c.loop_spread_drop <= 0 or half == 0:
        return c.loop_sigma_m, c.loop_sigma_m, 0.0
    grid = ridge.response_grid(pts, fld.values, fld.ox, fld.oy, fld.res, found, half)
    cov, inside = ridge.match_spread(grid, fld.res, c.loop_spread_drop)
    s_big, s_small, axis = ridge.principal_sigmas(cov, c.loop_sigma_m, float(found[2]))
    if not inside or s_big > c.loop_ridge_ratio * s_small:  # a ridge: the match says nothing along it
        s_big = max(s_big, c.loop_window_m / 2)
    return s_big, s_small, axis
