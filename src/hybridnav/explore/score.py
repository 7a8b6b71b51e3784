"""A built map scored against the world it maps (the simulator's truth, never shown to the robot): the share of the
free area mapped, the surfaces matched both ways, the trajectory's error."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hybridnav.explore.drive import SimulatedDrive
from hybridnav.geometry import compose_all, dilate8, label8, to_frame, transform
from hybridnav.world.registry import load_map


def reachable_free(
    world: Any, res: float, xy: tuple[float, float], radius_m: float = 0.0
) -> tuple[np.ndarray, tuple[float, float]]:
    """The world's free cells (with ``radius_m`` of clearance: where a robot's centre can be) 8-connected to the
    point ``xy`` (m) at ``res`` (all of them when ``xy`` is not on one), and the grid's origin."""
    from hybridnav.planning.costmap import INSCRIBED, Costmap, CostmapConfig

    cm = Costmap.from_world_at(
        world, CostmapConfig(resolution_m=res, inflation_radius_m=radius_m, inscribed_radius_m=radius_m)
    )
    free = ~cm.static_lethal & ~cm.unknown & (cm.cost < INSCRIBED)
    labels, _ = label8(free)
    j = int((xy[0] - cm.origin[0]) / res)
    i = int((xy[1] - cm.origin[1]) / res)
    if not (0 <= i < free.shape[0] and 0 <= j < free.shape[1]) or labels[i, j] == 0:
        return free, cm.origin
    return labels == labels[i, j], cm.origin


def world_free_area(world: Any, res: float, start_xy: tuple[float, float]) -> tuple[np.ndarray, tuple[float, float]]:
    """The world's free cells with all 8 neighbours free that are 8-connected to the start (the area a LiDAR can
    see from where the robot can go), at ``res``."""

    reach, origin = reachable_free(world, res, start_xy)
    return reach & ~dilate8(~reach), origin


def mapped_share(
    area: np.ndarray, area_origin: tuple[float, float], res: float, free: np.ndarray, origin: tuple[float, float],
    map_res: float, start: np.ndarray,
) -> float:  # fmt: skip
    """The share of ``area`` (world cells at ``res``) whose centres fall on ``free`` cells of a built map (origin
    and cell size ``map_res``, its frame the start pose ``start`` in the world)."""
    ii, jj = np.nonzero(area)
    if ii.size == 0:
        return 0.0
    wx = area_origin[0] + (jj + 0.5) * res
    wy = area_origin[1] + (ii + 0.5) * res
    mx, my = to_frame(np.column_stack((wx, wy)), start).T
    bj = np.floor((mx - origin[0]) / map_res).astype(int)
    bi = np.floor((my - origin[1]) / map_res).astype(int)
    ok = (bi >= 0) & (bi < free.shape[0]) & (bj >= 0) & (bj < free.shape[1])
    hit = np.zeros(ii.size, bool)
    hit[ok] = free[bi[ok], bj[ok]]
    return float(hit.mean())


def map_match(
    grid: Any, world: Any, start: np.ndarray, reach_from: tuple[float, float] | None = None,
    robot_radius_m: float = 0.0,
) -> dict[str, float]:  # fmt: skip
    """The written map's occupied cells against the world's surfaces that face the space the robot can reach
    from ``reach_from`` (world frame, m; None: the start pose's position): the cells its body (a circle of
    ``robot_radius_m``) can cover. The map is placed by the start pose alone. ``complete``: those surface cells
    within one cell of a built occupied cell; ``precise``: the built occupied cells within one cell of any surface
    cell. Surfaces no robot inside can face (the outer faces of a building's walls, a gap between double walls
    narrower than the robot) do not count."""
    from hybridnav.slam.metrics import map_agreement

    surf, origin = surface_cells(world, grid.resolution)
    xy = reach_from if reach_from is not None else (float(start[0]), float(start[1]))
    reach, reach_origin = reachable_free(world, grid.resolution, xy, robot_radius_m)
    body = reach
    for _ in range(int(math.ceil(robot_radius_m / grid.resolution)) + 1):
        body = dilate8(body)
    facing = surf & body if reach.shape == surf.shape and reach_origin == origin else surf
    built, outside = built_on_world(grid, start, surf.shape, origin)
    complete, _ = map_agreement(built, facing)
    _, precise = map_agreement(built, surf)
    if outside:  # built cells off the world count against precision
        precise *= float(built.sum()) / float(built.sum() + outside)
    return {"complete": complete, "precise": precise}


def rms(d: np.ndarray) -> float:
    """The RMS length of the rows of ``d`` (n, 2)."""
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def surface_cells(world: Any, res: float) -> tuple[np.ndarray, tuple[float, float]]:
    """The world's static occupied cells that border free space (the surfaces a LiDAR can see), at ``res``."""
    from hybridnav.planning.costmap import Costmap, CostmapConfig

    cm = Costmap.from_world_at(world, CostmapConfig(resolution_m=res, inflation_radius_m=0.0, inscribed_radius_m=0.0))
    occ = cm.static_lethal
    free = ~occ & ~cm.unknown

    return occ & dilate8(free), cm.origin


def built_on_world(
    grid: Any, pose: np.ndarray, shape: tuple[int, int], origin: tuple[float, float]
) -> tuple[np.ndarray, int]:
    """A built map's occupied cells on a world grid of ``shape`` and ``origin`` (the grid's cell size), the map's
    frame placed at ``pose`` (x, y, yaw) in the world: the boolean grid, and how many fell outside it."""
    ii, jj = np.nonzero(grid.occupied())
    mx = grid.origin[0] + (jj + 0.5) * grid.resolution
    my = grid.origin[1] + (ii + 0.5) * grid.resolution
    wx, wy = transform(np.column_stack((mx, my)), pose).T
    built = np.zeros(shape, np.bool_)
    bj = np.floor((wx - origin[0]) / grid.resolution).astype(int)
    bi = np.floor((wy - origin[1]) / grid.resolution).astype(int)
    ok = (bi >= 0) & (bi < shape[0]) & (bj >= 0) & (bj < shape[1])
    built[bi[ok], bj[ok]] = True
    return built, int((~ok).sum())


def score_sim(result: Any, sd: SimulatedDrive) -> dict[str, Any]:
    """ATE (m) of every scan's pose against the truth, and the built map against the world's surfaces (completeness:
    the share of surface cells within one cell of a built occupied cell; precision: the reverse), after aligning
    the built map with the transform that best fits the trajectory to the truth."""
    from hybridnav.slam.metrics import align_2d, map_agreement
    from hybridnav.slam.output import render_result

    est = result.scan_poses[:, :2]
    tr, ate = align_2d(est, sd.truth[:, :2])
    _, ate_odom = align_2d(sd.drive.odom[:, :2], sd.truth[:, :2])
    grid = render_result(result)
    surf, origin = surface_cells(load_map(sd.map_name), grid.resolution)
    built, outside = built_on_world(grid, tr, surf.shape, origin)
    seen = seen_cells(sd, surf.shape, origin, grid.resolution) & dilate8(surf)
    seen_surf = surf & dilate8(seen)
    complete, _ = map_agreement(built, seen_surf)
    complete_all, precise_all = map_agreement(built, surf)
    return {
        "ate_m": ate,
        "ate_odometry_m": ate_odom,
        "surface_matched": complete,
        "surface_cells": int(seen_surf.sum()),
        "built_matched": precise_all,
        "all_surfaces_matched": complete_all,
        "built_outside_world": outside,
    }


def seen_cells(sd: SimulatedDrive, shape: tuple[int, int], origin: tuple[float, float], res: float) -> np.ndarray:
    """The cells the drive's returns hit, placed from the true poses (what the sensor saw of the world)."""
    d = sd.drive
    out = np.zeros(shape, np.bool_)
    for i in range(len(d)):
        pts = d.points(i, d.range_max)
        if not pts.shape[0]:
            continue
        wx, wy = transform(pts, sd.truth[i]).T
        bj = np.floor((wx - origin[0]) / res).astype(int)
        bi = np.floor((wy - origin[1]) / res).astype(int)
        ok = (bi >= 0) & (bi < shape[0]) & (bj >= 0) & (bj < shape[1])
        out[bi[ok], bj[ok]] = True
    return out


def trajectory_errors(start: np.ndarray, poses: np.ndarray, live: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """The RMS position errors (m) against the true poses ``truth`` (n, 3; world frame) of the written map's scan
    poses ``poses`` and of the live estimates ``live`` (map frame, placed in the world by the start pose
    ``start``, no fitting: ``ate_m``, ``ate_live_m``), and of the written poses after the best rigid alignment
    (``ate_aligned_m``)."""
    from hybridnav.slam.metrics import absolute_trajectory_error

    return {
        "ate_m": rms(compose_all(start, poses)[:, :2] - truth[:, :2]),
        "ate_live_m": rms(compose_all(start, live)[:, :2] - truth[:, :2]),
        "ate_aligned_m": absolute_trajectory_error(poses, truth),
    }
