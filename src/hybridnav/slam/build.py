"""``hybridnav slam build``: a drive in, a map folder out (new, or continuing the map of an earlier folder)."""

from __future__ import annotations

import math
import pathlib
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from hybridnav.geometry import between, compose, transform
from hybridnav.slam import bnb
from hybridnav.slam.config import SlamConfig, SlamResult
from hybridnav.slam.logs import Drive, SlamInputError, read_drive
from hybridnav.slam.mapper import Mapper, Progress, build_map
from hybridnav.slam.scan import Field, voxel_filter


def slam_config(overrides: Mapping[str, Any] | None = None, base: SlamConfig | None = None) -> SlamConfig:
    """SlamConfig from ``overrides`` (field: value; unknown fields name the close matches) over ``base``."""
    from hybridnav.config import from_mapping, to_dict

    merged = {**(to_dict(base) if base is not None else {}), **dict(overrides or {})}
    return from_mapping(SlamConfig, merged, "slam config")


#: a global placement is ambiguous when another pose, away from the best, scores this share of the best's score
AMBIGUOUS_SHARE = 0.9


def _placement_query(mapper: Mapper, drive: Drive, travel_m: float = 1.0) -> tuple[np.ndarray, int]:
    """The returns of the drive's first scans (up to ``travel_m`` of odometry, every fifth), in the frame of the
    first usable one, and that scan's index: a few scans say more about the place than one."""
    c = mapper.cfg
    first = next((i for i in range(min(len(drive), 50)) if drive.points(i, c.max_range_m).shape[0] >= c.min_points), -1)
    if first < 0:
        raise SlamInputError(f"{drive.source}: none of the first 50 scans has {c.min_points} returns to place it")
    parts = []
    for i in range(first, len(drive), 5):
        rel = between(drive.odom[first], drive.odom[i])
        if math.hypot(rel[0], rel[1]) > travel_m:
            break
        parts.append(transform(drive.points(i, c.max_range_m), rel))
    return voxel_filter(np.concatenate(parts), c.match_resolution_m), first


def place_drive(mapper: Mapper, drive: Drive, hint: np.ndarray | None = None) -> np.ndarray:
    """Where ``drive`` starts on ``mapper``'s map (the pose of its first odometry pose, map frame): its first scans
    searched by branch and bound over the whole map and every heading, or within 1 m and 30 degrees of ``hint``,
    then refined. An error when they fit nowhere well enough, or (without a hint) when another place fits almost
    as well (a symmetric building: give --initial-pose)."""
    c = mapper.cfg
    q, i = _placement_query(mapper, drive)
    kfs, poses = mapper.keyframes, list(mapper.poses)
    world = np.concatenate([transform(kf.surface(c)[0], p) for kf, p in zip(kfs, poses, strict=True)])
    coarse = Field.of(world, c.loop_resolution_m, c.loop_resolution_m)
    h, w = coarse.values.shape
    reach = float(np.hypot(q[:, 0], q[:, 1]).max())
    step = max(math.acos(max(-1.0, 1.0 - c.loop_resolution_m**2 / (2.0 * max(reach, 1.0) ** 2))), 2e-3)
    if hint is None:
        center = np.array([coarse.ox + w * coarse.res / 2, coarse.oy + h * coarse.res / 2, 0.0])
        half, half_angle = int(math.ceil(max(h, w) / 2)) + 1, math.pi
    else:
        center = compose(np.asarray(hint, float), between(drive.odom[0], drive.odom[i]))
        half, half_angle = int(round(1.0 / coarse.res)), math.radians(30.0)
    levels = max(1, int(math.ceil(math.log2(max(half, 2)))) - 1)

    pool = bnb.max_pool_stack(coarse.values, levels)

    def search(exclude: np.ndarray) -> np.ndarray:
        x0, y0, th0 = float(center[0]), float(center[1]), float(center[2])
        found: np.ndarray = bnb.branch_and_bound(
            q, pool, coarse.ox, coarse.oy, coarse.res, x0, y0, th0, half, half_angle, step,
            c.loop_min_response_coarse, exclude, 1.0, math.radians(30.0),
        )  # fmt: skip
        return found

    best = search(np.zeros((0, 3)))
    advice = "; give --initial-pose X Y YAW" if hint is None else "; is --initial-pose right?"
    if best[3] < c.loop_min_response_coarse:
        raise SlamInputError(f"{drive.source}: its first scans fit nowhere on the map (best response "
                             f"{max(best[3], 0):.2f} < {c.loop_min_response_coarse}){advice}")  # fmt: skip
    if hint is None:
        # does a pose more than 1 m or 30 degrees away from the best fit about as well?
        other = search(best[None, :3].copy())
        if other[3] >= AMBIGUOUS_SHARE * best[3]:
            raise SlamInputError(
                f"{drive.source}: its first scans fit the map about as well at ({best[0]:.2f}, {best[1]:.2f}, "
                f"{best[2]:.2f}) as at ({other[0]:.2f}, {other[1]:.2f}, {other[2]:.2f}) (responses {best[3]:.2f}, "
                f"{other[3]:.2f}); give --initial-pose X Y YAW"
            )
    fine = Field.of_keyframes(kfs, poses, c, c.match_resolution_m, c.match_smear_m, best, c.max_range_m + 1.0)
    pose, resp = mapper.match(q, fine, best[:3], 2 * c.loop_resolution_m, c.match_resolution_m, 2 * step, step, False)
    if resp < c.loop_min_response_fine:
        raise SlamInputError(f"{drive.source}: its first scans match the map only weakly (response {resp:.2f} < "
                             f"{c.loop_min_response_fine}){advice}")  # fmt: skip
    # the first usable scan's pose, carried back to the drive's first odometry pose
    return compose(pose, between(drive.odom[i], drive.odom[0]))


def print_progress(p: dict[str, Any]) -> None:
    """The progress line on stderr: scans done, keyframes, loop closures, rate and ETA (or the final stage)."""
    if "stage" in p:
        print(f"\r  slam: {p['keyframes']} keyframes, {p['loops']} loop closures; {p['stage']}   ", end="",
              file=sys.stderr, flush=True)  # fmt: skip
        return
    text = (
        f"\r  slam: {p['scans']}/{p['total']} scans, {p['keyframes']} keyframes, {p['loops']} loop closures, "
        f"{p['scans_per_s']:.0f} scans/s, ETA {p['eta_s']:.0f} s   "
    )
    print(text, end="", file=sys.stderr, flush=True)


def run_build(
    source: str | pathlib.Path | Drive,
    out: str | pathlib.Path,
    config: SlamConfig | None = None,
    continue_from: str | pathlib.Path | None = None,
    initial_pose: tuple[float, float, float] | None = None,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    progress: Progress | None = None,
    kind: str | None = None,
) -> SlamResult:
    """Read the drive at ``source`` (``kind``: "log", "bag" or None for either; or a drive already read), map
    it (continuing the map in ``continue_from``, the drive starting at ``initial_pose`` on it or wherever its
    first scan fits), and write the folder ``out``."""
    from hybridnav.slam.output import write_result
    from hybridnav.slam.store import load_mapper

    t0 = time.perf_counter()
    drive = source if isinstance(source, Drive) else read_drive(source, scan_topic, odom_topic, kind)
    read_s = time.perf_counter() - t0
    mapper = None
    start = None
    if continue_from is not None:
        mapper = load_mapper(continue_from, config)
        hint = np.asarray(initial_pose, float) if initial_pose is not None else None
        start = place_drive(mapper, drive, hint)
    elif initial_pose is not None:
        start = np.asarray(initial_pose, float)
    cfg = config or (mapper.cfg if mapper is not None else SlamConfig())
    result = build_map(drive, cfg, progress, mapper=mapper or Mapper(cfg), start=start)
    result.stats["read_s"] = read_s
    result.stats["source"] = drive.source
    if continue_from is not None:
        result.stats["continued_from"] = str(continue_from)
    t1 = time.perf_counter()
    write_result(result, out)
    result.stats["write_s"] = time.perf_counter() - t1
    return result
