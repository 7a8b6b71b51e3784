"""A new keyframe matched to the recent ones: the local field of the keyframes near the odometry's guess, the
search window around the guess, and the wide search (branch and bound on a coarse field) where the window's best is
weak or on its edge, as when odometry slipped."""

from __future__ import annotations

import math

import numpy as np

from hybridnav.geometry import between
from hybridnav.slam import bnb
from hybridnav.slam import kernels as K
from hybridnav.slam.closure import Matcher
from hybridnav.slam.config import Keyframe, SlamConfig
from hybridnav.slam.scan import Field, adaptive_voxel_filter, branch_and_bound_2, farthest_return, search_box, yaw_step


def local_field(
    cfg: SlamConfig, keyframes: list[Keyframe], poses: np.ndarray, guess: np.ndarray, points: np.ndarray
) -> Field | None:
    """The field of the recent ``keyframes`` (at ``poses``, map frame) near ``guess``, over the box that ``points``
    (base frame) can touch from anywhere in the search windows."""
    c = cfg
    near: list[int] = []
    for k in range(len(keyframes) - 1, -1, -1):
        if len(near) >= c.buffer_size:
            break
        if math.hypot(*(poses[k, :2] - guess[:2])) <= c.buffer_distance_m:
            near.append(k)
    if not near or sum(keyframes[k].points.shape[0] for k in near) < c.min_points:
        return None
    margin = 3 * c.match_smear_m + 2 * c.match_resolution_m
    box = search_box(points, guess, c.search_half_m, c.search_half_angle_rad, margin)
    if c.wide_search_half_angle_rad > 0:  # the wider search reads the same field
        wide = search_box(points, guess, c.wide_search_half_m, c.wide_search_half_angle_rad, margin)
        box = (np.minimum(box[0], wide[0]), np.maximum(box[1], wide[1]))
    return Field.of_keyframes(
        [keyframes[k] for k in near],
        [poses[k] for k in near],
        c,
        c.match_resolution_m,
        c.match_smear_m,
        box=box,
    )


def match_local(
    cfg: SlamConfig, pts: np.ndarray, fld: Field | None, guess: np.ndarray, match: Matcher, counts: dict[str, int]
) -> tuple[str, np.ndarray]:
    """A new keyframe's returns ``pts`` matched on the local field around ``guess`` (its window, then the wide
    search where the window's best is on its edge or weak): ("match", pose), or ("odometry", ``guess``) when
    nothing responds enough. ``match``: the mapper's scan matcher; ``counts``: its counters (the wide searches)."""
    c = cfg
    if fld is None:
        return "odometry", guess
    half, step = c.search_half_m, c.search_step_m
    pose, resp = match(pts, fld, guess, half, step, c.search_half_angle_rad, c.search_angle_step_rad)
    if c.wide_search_half_angle_rad > 0 and (resp < c.wide_search_below or on_edge(cfg, pose, guess)):
        pose, resp = wide_match(cfg, pts, fld, guess, pose, resp, match, counts)
    return ("match", pose) if resp >= c.min_match_response else ("odometry", guess)


def on_edge(cfg: SlamConfig, pose: np.ndarray, guess: np.ndarray) -> bool:
    """Whether ``pose`` found by the local search lies on (or beyond) its window's edge around ``guess``: the
    best may lie outside, where odometry that slipped put the robot."""
    c = cfg
    d = between(guess, pose)
    edge_m = c.search_half_m - c.search_step_m * 0.5
    edge_rad = c.search_half_angle_rad - c.search_angle_step_rad * 0.5
    return bool(abs(d[0]) >= edge_m or abs(d[1]) >= edge_m or abs(d[2]) >= edge_rad)


def wide_match(
    cfg: SlamConfig, pts: np.ndarray, fld: Field, guess: np.ndarray, pose: np.ndarray, resp: float, match: Matcher,
    counts: dict[str, int],
) -> tuple[np.ndarray, float]:  # fmt: skip
    """The local match searched again over the wide window around ``guess`` (branch and bound on a coarse
    field of the same surfaces, then refined on ``fld``); the better of it and (``pose``, ``resp``)."""
    c = cfg
    counts["wide_searches"] = counts.get("wide_searches", 0) + 1
    if fld.ref is None:
        return pose, resp
    reach = min(farthest_return(pts), c.max_range_m)
    res = c.loop_resolution_m
    h, w = fld.values.shape
    box = (np.array([fld.ox, fld.oy]), np.array([fld.ox + w * fld.res, fld.oy + h * fld.res]))
    coarse = Field.of(fld.ref, res, res, box=box)
    half_cells = int(round(c.wide_search_half_m / res))
    levels = max(1, int(math.ceil(math.log2(max(half_cells, 2)))) - 1)
    pool = bnb.max_pool_stack(coarse.values, levels)
    step = yaw_step(res, reach)
    query = adaptive_voxel_filter(pts, res, c.loop_query_points // 2)
    best = branch_and_bound_2(query, pool, coarse, guess, half_cells, c.wide_search_half_angle_rad, step, 0.0)
    if best[3] < 0:
        return pose, resp
    found, found_resp = match(pts, fld, best[:3], 2 * res, c.match_resolution_m, 2 * step, step, False)
    if found_resp >= max(resp + c.wide_search_gain, c.wide_search_min_response):
        counts["wide_kept"] = counts.get("wide_kept", 0) + 1
        return found, found_resp
    return pose, resp


def match_scan(
    cfg: SlamConfig,
    penalties: np.ndarray,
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
    pen = penalties if penalize else np.zeros(4)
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
            cfg.refine_iterations,
            2.0 * fld.res + step_m,
            cfg.match_smear_m / 2,
        )
        out[3] = K.mean_value(pts, fld.values, fld.ox, fld.oy, fld.res, out[:3].copy())
    else:
        out = K.refine(pts, fld.values, fld.ox, fld.oy, fld.res, best[:3].copy(), cfg.refine_iterations)
    pose = out[:3].copy()
    # Gauss-Newton stays near its start: a step beyond the search cell means it left the basin
    if (
        math.hypot(pose[0] - best[0], pose[1] - best[1]) > 2 * step_m + fld.res
        or abs(pose[2] - best[2]) > 2 * angle_step
    ):
        return best[:3].copy(), float(K.mean_value(pts, fld.values, fld.ox, fld.oy, fld.res, best[:3].copy()))
    return pose, float(out[3])
