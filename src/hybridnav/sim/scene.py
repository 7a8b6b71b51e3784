"""Compile a :class:`~hybridnav.world.maps.WorldMap` into the flat arrays the kernels use."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.geometry import largest_component
from hybridnav.sim.arrays import MovingObstacles, StaticScene, TargetShape
from hybridnav.sim.clearance import clear_cells
from hybridnav.sim.config import TargetConfig
from hybridnav.sim.layout import (
    KIND_BOX,
    KIND_CIRCLE,
    LOOP_SPEED,
    LOOP_YAW,
    MAT_GRID,
    MAT_OBSTACLE,
    MAT_TARGET_BOX,
    MAT_TARGET_TROPHY,
    MAT_WALL,
    MOTION_ORBIT,
    MOTION_RANDOM,
    MOTION_WAYPOINTS,
    ORBIT_CX,
    ORBIT_CY,
    ORBIT_PHASE,
    ORBIT_R,
    ORBIT_RATE,
    ORBIT_YAW,
    SHAPE_BOX,
    SHAPE_DISC,
    WALK_HAS_START,
    WALK_SPEED,
    WALK_TURN_STD,
    WALK_X0,
    WALK_X1,
    WALK_Y0,
    WALK_Y1,
    WALK_YAW,
)
from hybridnav.world.maps import WorldMap

#: RGB of each material (rows indexed by the MAT_* codes of :mod:`hybridnav.sim.layout`)
PALETTE = np.array(
    [
        [176, 172, 160],  # wall
        [70, 110, 170],  # static obstacle
        [60, 150, 90],  # moving obstacle
        [150, 150, 145],  # grid wall
        [205, 25, 25],  # target box (red)
        [215, 175, 45],  # target trophy (gold)
    ],
    dtype=np.float64,
)


@dataclass(frozen=True)
class Scene:
    """Static geometry, moving-obstacle specification and spawn cells of one map, as kernel arrays."""

    name: str
    bounds: np.ndarray  # (4,) xmin, ymin, xmax, ymax
    boxes: np.ndarray  # (B, 7)
    circles: np.ndarray  # (C, 4)
    segs: np.ndarray  # (S, 5)
    polys: np.ndarray  # (P, 2) int64
    grid: np.ndarray  # (H, W) uint8, or (0, 0)
    gmeta: np.ndarray  # (6,)
    # moving obstacles, K of them
    m_kind: np.ndarray  # (K,) int64: 0 circle, 1 box
    m_size: np.ndarray  # (K, 2): radius, 0 | half_length, half_width
    m_type: np.ndarray  # (K,) int64 motion code
    m_params: np.ndarray  # (K, 8)
    m_wp: np.ndarray  # (K, Wmax+1, 2) closed loop, last = first
    m_cum: np.ndarray  # (K, Wmax+1) cumulative arc length
    m_nwp: np.ndarray  # (K,) int64 number of loop vertices + 1
    m_slot: np.ndarray  # (K,) int64 slot in the per-env dbox or dcircle array
    n_dbox: int
    n_dcircle: int
    # spawn cells: lower-left corners (M, 2) of cells of side spawn_res whose centre has clearance
    spawn_cells: np.ndarray
    spawn_res: float
    # target: tiers (T, 5) kind(0 box,1 circle), a (hl or r), b (hw), z_lo, z_hi; lidar tier index or -1
    t_tiers: np.ndarray
    t_lidar_tier: int
    t_material: int
    t_footprint_r: float  # radius of a disc holding the target's footprint

    @property
    def has_moving(self) -> bool:
        return bool(self.m_kind.shape[0] > 0)

    def static(self) -> StaticScene:
        """The static geometry as the kernels take it."""
        return StaticScene(self.boxes, self.circles, self.segs, self.polys, self.grid, self.gmeta)

    def moving(self) -> MovingObstacles:
        """The moving obstacles as the kernels take them."""
        return MovingObstacles(
            self.m_kind, self.m_size, self.m_type, self.m_params, self.m_wp, self.m_cum, self.m_nwp, self.m_slot
        )

    def target(self) -> TargetShape:
        """The target's shape as the kernels take it."""
        return TargetShape(self.t_tiers, int(self.t_lidar_tier), int(self.t_material))


def _box_row(cx: float, cy: float, yaw: float, hl: float, hw: float, mat: int) -> list[float]:
    return [cx, cy, math.cos(yaw), math.sin(yaw), hl, hw, float(mat)]


def target_tiers(cfg: TargetConfig) -> tuple[np.ndarray, int]:
    """The target's shape as stacked tiers, and the material index."""
    if cfg.kind == "box":
        hl, hw = cfg.box_size_m[0] / 2, cfg.box_size_m[1] / 2
        return np.array([[SHAPE_BOX, hl, hw, 0.0, cfg.box_height_m]]), MAT_TARGET_BOX
    s = cfg.trophy_scale
    tiers = np.array(
        [
            [SHAPE_DISC, 0.08 * s, 0.0, 0.00 * s, 0.04 * s],  # base
            [SHAPE_DISC, 0.025 * s, 0.0, 0.04 * s, 0.20 * s],  # stem
            [SHAPE_DISC, 0.10 * s, 0.0, 0.20 * s, 0.34 * s],  # cup
        ]
    )
    return tiers, MAT_TARGET_TROPHY


def _static_arrays(world: WorldMap) -> tuple[np.ndarray, ...]:
    """The static primitives as kernel arrays: boxes, circles, segments, polygons (segment ranges), grid, grid meta."""
    boxes = [_box_row(b.center[0], b.center[1], b.yaw, b.size[0] / 2, b.size[1] / 2, MAT_WALL) for b in world.boxes]
    circles = [[c.center[0], c.center[1], c.radius, float(MAT_OBSTACLE)] for c in world.circles]
    segs: list[list[float]] = []
    polys: list[list[int]] = []
    for p in world.polygons:
        start = len(segs)
        pv = p.vertices
        for i in range(len(pv)):
            a, b = pv[i], pv[(i + 1) % len(pv)]
            segs.append([a[0], a[1], b[0], b[1], float(MAT_OBSTACLE)])
        polys.append([start, len(segs)])
    for ls in world.lines:
        vs: list[tuple[float, float]] = list(ls.vertices) + ([ls.vertices[0]] if ls.closed else [])
        for a, b in zip(vs[:-1], vs[1:], strict=True):
            segs.append([a[0], a[1], b[0], b[1], float(MAT_WALL)])
    if world.grid is not None:
        g = world.grid
        grid = np.ascontiguousarray(g.occupied_mask(world.unknown_is_occupied), dtype=np.uint8)
        gmeta = np.array(
            [g.origin[0], g.origin[1], math.cos(g.origin[2]), math.sin(g.origin[2]), g.resolution, MAT_GRID],
            dtype=np.float64,
        )
    else:
        grid = np.zeros((0, 0), dtype=np.uint8)
        gmeta = np.array([0.0, 0.0, 1.0, 0.0, 1.0, MAT_GRID])
    return (
        np.array(boxes, dtype=np.float64).reshape(-1, 7),
        np.array(circles, dtype=np.float64).reshape(-1, 4),
        np.array(segs, dtype=np.float64).reshape(-1, 5),
        np.array(polys, dtype=np.int64).reshape(-1, 2),
        grid,
        gmeta,
    )


def _moving_arrays(world: WorldMap) -> dict[str, Any]:
    """The moving obstacles as kernel arrays: the ``m_*`` fields of :class:`Scene`, ``n_dbox`` and ``n_dcircle``."""
    k = len(world.moving)
    wmax = max([len(m.motion.waypoints) for m in world.moving] + [1])
    m_kind = np.zeros(k, dtype=np.int64)
    m_size = np.zeros((k, 2))
    m_type = np.zeros(k, dtype=np.int64)
    m_params = np.zeros((k, 8))
    m_wp = np.zeros((k, wmax + 1, 2))
    m_cum = np.zeros((k, wmax + 1))
    m_nwp = np.zeros(k, dtype=np.int64)
    m_slot = np.zeros(k, dtype=np.int64)
    n_dbox = n_dcircle = 0
    for i, m in enumerate(world.moving):
        if m.shape == "circle":
            m_kind[i] = KIND_CIRCLE
            m_size[i] = (m.radius, 0.0)
            m_slot[i] = n_dcircle
            n_dcircle += 1
        else:
            m_kind[i] = KIND_BOX
            m_size[i] = (m.size[0] / 2, m.size[1] / 2)
            m_slot[i] = n_dbox
            n_dbox += 1
        mo = m.motion
        if mo.type == "orbit":
            m_type[i] = MOTION_ORBIT
            m_params[i, ORBIT_CX], m_params[i, ORBIT_CY] = mo.center
            m_params[i, ORBIT_R] = mo.radius
            m_params[i, ORBIT_RATE] = 2 * math.pi / mo.period_s
            m_params[i, ORBIT_PHASE] = math.radians(mo.phase_deg)
            m_params[i, ORBIT_YAW] = m.yaw
        elif mo.type == "waypoints":
            m_type[i] = MOTION_WAYPOINTS
            pts = np.array(list(mo.waypoints) + [mo.waypoints[0]], dtype=np.float64)
            n = pts.shape[0]
            m_wp[i, :n] = pts
            seg_len = np.hypot(*(pts[1:] - pts[:-1]).T)
            m_cum[i, 1:n] = np.cumsum(seg_len)
            m_nwp[i] = n
            m_params[i, LOOP_SPEED] = mo.speed_mps
            m_params[i, LOOP_YAW] = m.yaw
        else:
            m_type[i] = MOTION_RANDOM
            region = mo.region or world.bounds
            m_params[i, WALK_SPEED] = mo.speed_mps
            m_params[i, WALK_TURN_STD] = math.radians(mo.turn_std_deg)
            m_params[i, WALK_X0], m_params[i, WALK_Y0], m_params[i, WALK_X1], m_params[i, WALK_Y1] = region
            m_params[i, WALK_HAS_START] = -1.0 if m.start is None else 1.0
            if m.start is not None:
                m_wp[i, 0] = m.start
            m_params[i, WALK_YAW] = m.yaw
    return {"m_kind": m_kind, "m_size": m_size, "m_type": m_type, "m_params": m_params, "m_wp": m_wp,
            "m_cum": m_cum, "m_nwp": m_nwp, "m_slot": m_slot, "n_dbox": n_dbox, "n_dcircle": n_dcircle}  # fmt: skip


def _spawn_cells(world: WorldMap, need: float, statics: tuple[np.ndarray, ...]) -> tuple[np.ndarray, float]:
    """The centres of the cells (largest connected region) where a body needing ``need`` m of clearance can
    spawn, and the cell size (m)."""
    sx0, sy0, sx1, sy1 = world.spawn_region or world.bounds
    res = 0.05
    if world.grid is not None:
        res = max(world.grid.resolution, 0.05)
    nx = max(1, int(math.ceil((sx1 - sx0) / res)))
    ny = max(1, int(math.ceil((sy1 - sy0) / res)))
    while nx * ny > 4_000_000:
        res *= 1.5
        nx = max(1, int(math.ceil((sx1 - sx0) / res)))
        ny = max(1, int(math.ceil((sy1 - sy0) / res)))
    ok = clear_cells(sx0, sy0, res, nx, ny, need, 0.0, *statics)
    if ok.any():
        ok = largest_component(ok)
    js, is_ = np.nonzero(ok)
    return np.stack([sx0 + is_ * res, sy0 + js * res], axis=1).astype(np.float64).reshape(-1, 2), res


def build_scene(
    world: WorldMap, robot_radius_m: float, target: TargetConfig, spawn_margin_m: float, lidar_height_m: float
) -> Scene:
    """Flatten ``world`` into kernel arrays and precompute where a robot of ``robot_radius_m`` can spawn."""
    statics = _static_arrays(world)
    boxes_a, circles_a, segs_a, polys_a, grid, gmeta = statics
    tiers, tmat = target_tiers(target)
    lidar_tier = -1
    footprint = 0.0
    for ti in range(tiers.shape[0]):
        footprint = max(footprint, math.hypot(tiers[ti, 1], tiers[ti, 2]))
        if tiers[ti, 3] <= lidar_height_m <= tiers[ti, 4]:
            lidar_tier = ti  # the tier the LiDAR plane cuts; the LiDAR does not see the target without one
    cells, res = _spawn_cells(world, robot_radius_m + spawn_margin_m, statics)
    return Scene(
        name=world.name,
        bounds=np.array(world.bounds, dtype=np.float64),
        boxes=boxes_a,
        circles=circles_a,
        segs=segs_a,
        polys=polys_a,
        grid=grid,
        gmeta=gmeta,
        **_moving_arrays(world),
        spawn_cells=cells,
        spawn_res=res,
        t_tiers=tiers,
        t_lidar_tier=lidar_tier,
        t_material=tmat,
        t_footprint_r=footprint,
    )
