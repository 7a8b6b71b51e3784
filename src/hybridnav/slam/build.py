"""``hybridnav slam build``: a drive in, a map folder out (new, or continuing the map of an earlier folder)."""

from __future__ import annotations

import math
import pathlib
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from hybridnav.slam import kernels as K
from hybridnav.slam.logs import Drive, SlamInputError, read_drive
from hybridnav.slam.mapper import Field, Mapper, Progress, SlamConfig, SlamResult, build_map, transform, voxel_filter


def slam_config(overrides: Mapping[str, Any] | None = None, base: SlamConfig | None = None) -> SlamConfig:
    """SlamConfig from ``overrides`` (field: value; unknown fields name the close matches) over ``base``."""
    from hybridnav.config import from_mapping, to_dict

    merged = {**(to_dict(base) if base is not None else {}), **dict(overrides or {})}
    return from_mapping(SlamConfig, merged, "slam config")


def place_drive(mapper: Mapper, drive: Drive) -> np.ndarray:
    """Where ``drive`` starts on ``mapper``'s map: its first scan with enough returns, searched over the whole map
    and every heading (branch and bound), refined; an error when it fits nowhere well enough."""
    c = mapper.cfg
    pts = np.zeros((0, 2))
    for i in range(min(len(drive), 50)):
        pts = drive.points(i, c.max_range_m)
        if pts.shape[0] >= c.min_points:
            break
    if pts.shape[0] < c.min_points:
        raise SlamInputError(f"{drive.source}: none of the first 50 scans has {c.min_points} returns to place it")
    odom0 = drive.odom[i]
    q = voxel_filter(pts, c.match_resolution_m)
    world = np.concatenate([transform(kf.surface(c), p) for kf, p in zip(mapper.keyframes, mapper.poses, strict=True)])
    coarse = Field.of(world, c.loop_resolution_m, c.loop_resolution_m)
    h, w = coarse.values.shape
    cx, cy = coarse.ox + w * coarse.res / 2, coarse.oy + h * coarse.res / 2
    half = int(math.ceil(max(h, w) / 2)) + 1
    levels = max(1, int(math.ceil(math.log2(half))) - 1)
    pool = K.max_pool_stack(coarse.values, levels)
    reach = float(np.hypot(q[:, 0], q[:, 1]).max())
    step = max(math.acos(max(-1.0, 1.0 - c.loop_resolution_m**2 / (2.0 * max(reach, 1.0) ** 2))), 2e-3)
    best = K.branch_and_bound(
        q, pool, coarse.ox, coarse.oy, coarse.res, cx, cy, 0.0, half, math.pi, step, c.loop_min_response_coarse
    )
    if best[3] < c.loop_min_response_coarse:
        raise SlamInputError(
            f"{drive.source}: its first scan fits nowhere on the map (best response {max(best[3], 0):.2f} < "
            f"{c.loop_min_response_coarse}); give --initial-pose X Y YAW"
        )
    fine = Field.of(world, c.match_resolution_m, c.match_smear_m, best, c.max_range_m + 1.0)
    pose, resp = mapper.match(q, fine, best[:3], 2 * c.loop_resolution_m, c.match_resolution_m, 2 * step, step, False)
    if resp < c.loop_min_response_fine:
        raise SlamInputError(
            f"{drive.source}: its first scan matches the map only weakly (response {resp:.2f} < "
            f"{c.loop_min_response_fine}); give --initial-pose X Y YAW"
        )
    # the first scan's pose, carried back to the drive's first odometry pose
    from hybridnav.slam.mapper import between, compose

    return compose(pose, between(odom0, drive.odom[0]))


def print_progress(p: dict[str, Any]) -> None:
    """The progress line on stderr: scans done, keyframes, loop closures, rate and ETA."""
    text = (
        f"\r  slam: {p['scans']}/{p['total']} scans, {p['keyframes']} keyframes, {p['loops']} loop closures, "
        f"{p['scans_per_s']:.0f} scans/s, ETA {p['eta_s']:.0f} s   "
    )
    print(text, end="", file=sys.stderr, flush=True)


def run_build(
    source: str | pathlib.Path,
    out: str | pathlib.Path,
    config: SlamConfig | None = None,
    continue_from: str | pathlib.Path | None = None,
    initial_pose: tuple[float, float, float] | None = None,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    progress: Progress | None = None,
    kind: str | None = None,
) -> SlamResult:
    """Read the drive at ``source`` (``kind``: "log", "bag" or None for either), map it (continuing the map in
    ``continue_from``, the drive starting at ``initial_pose`` on it or wherever its first scan fits), and write the
    folder ``out``."""
    from hybridnav.slam.output import write_result
    from hybridnav.slam.store import load_mapper

    t0 = time.perf_counter()
    drive = read_drive(source, scan_topic, odom_topic, kind)
    read_s = time.perf_counter() - t0
    mapper = None
    start = None
    if continue_from is not None:
        mapper = load_mapper(continue_from, config)
        start = np.asarray(initial_pose, float) if initial_pose is not None else place_drive(mapper, drive)
    elif initial_pose is not None:
        start = np.asarray(initial_pose, float)
    cfg = config or (mapper.cfg if mapper is not None else SlamConfig())
    result = build_map(drive, cfg, progress, mapper=mapper or Mapper(cfg), start=start)
    result.stats["read_s"] = read_s
    result.stats["source"] = str(source)
    if continue_from is not None:
        result.stats["continued_from"] = str(continue_from)
    t1 = time.perf_counter()
    write_result(result, out)
    result.stats["write_s"] = time.perf_counter() - t1
    return result
