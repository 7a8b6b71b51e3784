"""Global localization on the map being built: where a scan lies on the whole map, searched without a guess
(Cartographer's global localization: its fast correlative matcher over every position and heading), and whether
that answer is unique enough to trust.

A robot that was carried off (a kidnap), slipped, or drove through a blank stretch has an odometry guess that no
longer says where it is: the local match is weak. The search here looks everywhere: branch and bound over the
whole map's coarse field and every heading, refined on the fine field of the keyframes near the answer, then the
same search once more with a square around the answer left out. A match is trusted when its fine response is
high and the best pose elsewhere (another room that looks alike, the next aisle) is clearly worse: Karto's
response-variance idea, taken to the whole map.

Frames: poses are (x, y, yaw) of the robot's base in the map frame (m, rad); returns are in the base frame."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from hybridnav.geometry import transform
from hybridnav.slam import bnb
from hybridnav.slam.closure import Matcher
from hybridnav.slam.config import Keyframe, SlamConfig
from hybridnav.slam.scan import Field, adaptive_voxel_filter, farthest_return, search_box, yaw_step


@dataclass(frozen=True)
class Relocalization:
    """A global search's answer: the pose (map frame), its coarse and fine responses, the fine response of the best
    pose away from it (-1: none), whether it is trusted, why (or why not), and the seconds it took."""

    pose: np.ndarray
    coarse: float
    fine: float
    second: float
    accepted: bool
    why: str
    seconds: float

    def to_json(self) -> dict[str, object]:
        return {
            "pose": [round(float(v), 4) for v in self.pose],
            "coarse": round(self.coarse, 4),
            "fine": round(self.fine, 4),
            "second": round(self.second, 4),
            "accepted": self.accepted,
            "why": self.why,
            "seconds": round(self.seconds, 3),
        }


class GlobalField:
    """The coarse field of every keyframe's surfaces (map frame) and its max-pooled levels, made again when the
    keyframes or their poses changed."""

    def __init__(self) -> None:
        self._key: tuple[int, float] | None = None
        self.field: Field | None = None
        self.pool: np.ndarray | None = None
        self.half_cells = 0
        self.centre = np.zeros(2)

    def of(self, cfg: SlamConfig, keyframes: list[Keyframe], poses: np.ndarray) -> tuple[Field, np.ndarray]:
        key = (len(keyframes), float(np.abs(poses).sum()))
        if self._key != key or self.field is None or self.pool is None:
            res = cfg.loop_resolution_m
            pts = np.concatenate([transform(kf.surface(cfg)[0], p) for kf, p in zip(keyframes, poses, strict=True)])
            fld = Field.of(pts, res, res)
            h, w = fld.values.shape
            self.half_cells = (max(h, w) + 1) // 2
            self.centre = np.array([fld.ox + 0.5 * w * res, fld.oy + 0.5 * h * res])
            levels = max(1, int(math.ceil(math.log2(max(self.half_cells, 2)))) - 1)
            self.field, self.pool, self._key = fld, bnb.max_pool_stack(fld.values, levels), key
        assert self.field is not None and self.pool is not None
        return self.field, self.pool


def relocalize(
    cfg: SlamConfig,
    keyframes: list[Keyframe],
    poses: np.ndarray,
    points: np.ndarray,
    match: Matcher,
    cache: GlobalField | None = None,
) -> Relocalization:
    """Where ``points`` (a scan's returns, base frame) lie on the map of ``keyframes`` at ``poses``, searched over
    the whole map and every heading; trusted when the fine response reaches ``relocalize_min_response`` and the
    best pose farther than ``relocalize_exclude_m`` from it (refined alike) responds at least
    ``relocalize_margin`` less. ``match``: the mapper's scan matcher (for the refinement); ``cache``: the global
    field to reuse."""
    c = cfg
    t0 = time.perf_counter()
    cache = cache or GlobalField()
    if not keyframes or points.shape[0] < c.min_points:
        why = f"fewer than {c.min_points} returns" if keyframes else "no map yet"
        return Relocalization(np.zeros(3), -1.0, -1.0, -1.0, False, why, time.perf_counter() - t0)
    coarse, pool = cache.of(c, keyframes, poses)
    query = adaptive_voxel_filter(points, c.loop_resolution_m, c.loop_query_points)
    step = yaw_step(c.loop_resolution_m, farthest_return(points))
    guess = np.array([cache.centre[0], cache.centre[1], 0.0])
    nothing = np.zeros((0, 3))

    def search(exclude: np.ndarray, exclude_m: float) -> np.ndarray:
        args = (
            query,
            pool,
            coarse.ox,
            coarse.oy,
            coarse.res,
            guess[0],
            guess[1],
            0.0,
            cache.half_cells,
            math.pi,
            step,
            0.0,
            exclude,
            exclude_m,
            4.0,
        )
        out: np.ndarray = bnb.branch_and_bound(*args)
        return out

    best = search(nothing, 0.0)
    if best[3] < 0:
        return Relocalization(best[:3].copy(), -1.0, -1.0, -1.0, False, "no pose", time.perf_counter() - t0)
    found, fine = _fine(c, keyframes, poses, points, best, step, match)
    second = search(best[None, :3].copy(), c.relocalize_exclude_m)
    second_fine = _fine(c, keyframes, poses, points, second, step, match)[1] if second[3] >= 0 else -1.0
    through = through_walls(coarse, found, points)
    if fine < c.relocalize_min_response:
        why = f"fine response {fine:.2f} < {c.relocalize_min_response:.2f}"
        accepted = False
    elif through > c.relocalize_max_through:
        why = f"{100 * through:.0f} % of its rays would pass through walls the map holds there"
        accepted = False
    elif second_fine > fine - c.relocalize_margin:
        why = (
            f"ambiguous: a pose {math.hypot(*(second[:2] - best[:2])):.1f} m away responds {second_fine:.2f} "
            f"against {fine:.2f}"
        )
        accepted = False
    else:
        why, accepted = "unique", True
    return Relocalization(
        found, float(best[3]), float(fine), float(second_fine), accepted, why, time.perf_counter() - t0
    )


def _fine(
    c: SlamConfig,
    keyframes: list[Keyframe],
    poses: np.ndarray,
    points: np.ndarray,
    coarse: np.ndarray,
    step: float,
    match: Matcher,
) -> tuple[np.ndarray, float]:
    """A coarse answer refined on the fine field of the keyframes near it: the pose and its response."""
    near = [k for k in range(len(keyframes)) if math.hypot(*(poses[k, :2] - coarse[:2])) <= c.buffer_distance_m]
    if not near:
        return coarse[:3].copy(), -1.0
    margin = 3 * c.match_smear_m + 2 * c.match_resolution_m
    box = search_box(points, coarse, 2 * c.loop_resolution_m, 2 * step, margin)
    fld = Field.of_keyframes(
        [keyframes[k] for k in near], [poses[k] for k in near], c, c.match_resolution_m, c.match_smear_m, box=box
    )
    return match(points, fld, coarse[:3], 2 * c.loop_resolution_m, c.match_resolution_m, 2 * step, step, False)


def through_walls(fld: Field, pose: np.ndarray, points: np.ndarray, clearance_m: float = 0.3, rays: int = 120) -> float:
    """The share of the rays to ``points`` (base frame; up to ``rays`` of them) that, from ``pose`` (map frame),
    pass a known surface of ``fld`` (a cell valued at least 0.9) more than ``clearance_m`` before their return: a
    scan that sees through the map's walls is not where the map would put it (the negative half of a beam model;
    a place that looks alike in what it returns can still differ in what it does not)."""
    if points.shape[0] == 0:
        return 0.0
    pts = points[np.linspace(0, points.shape[0] - 1, min(rays, points.shape[0])).astype(int)]
    r = np.hypot(pts[:, 0], pts[:, 1])
    a = np.arctan2(pts[:, 1], pts[:, 0]) + pose[2]
    steps = np.arange(0.0, max(float(r.max()) - clearance_m, 0.0), fld.res)
    if steps.size == 0:
        return 0.0
    along = steps[None, :]  # (1, S): the distances marched along every ray
    inside = along < (r - clearance_m)[:, None]
    x = pose[0] + along * np.cos(a)[:, None]
    y = pose[1] + along * np.sin(a)[:, None]
    j = np.floor((x - fld.ox) / fld.res).astype(int)
    i = np.floor((y - fld.oy) / fld.res).astype(int)
    h, w = fld.values.shape
    ok = inside & (i >= 0) & (i < h) & (j >= 0) & (j < w)
    hit = np.zeros_like(ok)
    hit[ok] = fld.values[i[ok], j[ok]] >= 0.9
    return float(np.mean(hit.any(axis=1)))
