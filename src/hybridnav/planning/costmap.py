"""A layered 2D costmap in ROS costmap_2d conventions: static layer, obstacle layer (from LiDAR), inflation.

Costs (uint8): 0 free, 1..252 inflated, 253 inscribed (the robot centre there means a collision), 254 lethal,
255 no information (unknown). Inflation is ROS's formula: a cell at distance d (m, between cell centres) from the
nearest lethal cell costs 254 at d = 0, 253 within the inscribed radius, and
``floor(252 * exp(-cost_scaling_factor * (d - inscribed_radius)))`` up to ``inflation_radius``, else 0.

Grid frame: cell (row j, column i) covers x in origin_x + [i, i+1) * resolution, y in origin_y + [j, j+1) * res
(row 0 at the bottom, as nav_msgs/OccupancyGrid); the costmap is axis-aligned in the map frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hybridnav.config import ConfigError
from hybridnav.errors import HybridnavError
from hybridnav.planning.edt import squared_edt as squared_edt
from hybridnav.planning.inflation import FREE as FREE
from hybridnav.planning.inflation import INSCRIBED as INSCRIBED
from hybridnav.planning.inflation import LETHAL as LETHAL
from hybridnav.planning.inflation import NO_INFORMATION as NO_INFORMATION
from hybridnav.planning.inflation import cost_table, inflate_window
from hybridnav.robot import TURTLEBOT3_BURGER
from hybridnav.types import LaserScan, Pose2D
from hybridnav.world.maps import WorldMap


class PlanningError(HybridnavError, ValueError):
    """A planning request is invalid (start or goal off the map or in an obstacle); the message says where."""


@dataclass(frozen=True)
class CostmapConfig:
    """Costmap parameters (defaults from the TurtleBot3 navigation configuration)."""

    resolution_m: float = 0.05
    inflation_radius_m: float = 1.0
    cost_scaling_factor: float = 3.0
    #: the robot's inscribed radius (m); a circular robot's radius
    inscribed_radius_m: float = TURTLEBOT3_BURGER.radius_m
    #: a polygon footprint's circumscribed radius (m); None: a circle (= the inscribed radius)
    circumscribed_radius_m: float | None = None
    #: LiDAR hits closer than this mark the obstacle layer (m)
    obstacle_range_m: float = 3.0
    #: rays clear the obstacle layer up to their hit or this range (m)
    raytrace_range_m: float = 3.5
    #: unknown map cells: True = lethal (255 is kept for planners that allow unknown)
    track_unknown: bool = True

    def __post_init__(self) -> None:
        if self.resolution_m <= 0 or self.inflation_radius_m < 0 or self.cost_scaling_factor < 0:
            raise ConfigError("costmap resolution must be > 0, inflation radius and scaling factor >= 0")


@njit(cache=True)
def update_obstacle_layer(
    obstacle: np.ndarray,
    static_lethal: np.ndarray,
    x0: float,
    y0: float,
    res: float,
    px: float,
    py: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    ranges: np.ndarray,
    valid: np.ndarray,
    markable: np.ndarray,
    obstacle_range: float,
    raytrace_range: float,
    ignore_x: float,
    ignore_y: float,
    ignore_r: float,
    bounds: np.ndarray,
) -> None:
    """Clear along each ray up to its hit (or the raytrace range), then mark the hits of ``markable`` beams
    within the obstacle range.

    ``bounds`` [j0, j1, i0, i1] grows to hold every cell whose value changed: a cell cleared and marked again in the
    same scan (an obstacle seen where it was) has not, so only what is new to the layer is re-inflated. Hits within
    ``ignore_r`` of (ignore_x, ignore_y) are not marked (the target the robot is driving to)."""
    h, w = obstacle.shape
    cleared = np.zeros((h, w), dtype=np.uint8)  # 1: cleared by this scan; 2: cleared and marked again
    cj0, cj1, ci0, ci1 = h, -1, w, -1  # the box of the cleared cells
    for b in range(dxs.shape[0]):
        r = ranges[b] if valid[b] else raytrace_range
        length = min(r, raytrace_range)
        # clear: walk the cells the ray crosses before its end point
        steps = int(length / (0.5 * res))
        for s in range(steps):
            t = s * 0.5 * res
            i = int(math.floor((px + t * dxs[b] - x0) / res))
            j = int(math.floor((py + t * dys[b] - y0) / res))
            if 0 <= i < w and 0 <= j < h and obstacle[j, i]:
                obstacle[j, i] = False
                cleared[j, i] = 1
                cj0, cj1, ci0, ci1 = min(cj0, j), max(cj1, j), min(ci0, i), max(ci1, i)
    for b in range(dxs.shape[0]):
        if not valid[b] or not markable[b] or ranges[b] > obstacle_range:
            continue
        hx = px + ranges[b] * dxs[b]
        hy = py + ranges[b] * dys[b]
        if ignore_r > 0.0 and math.hypot(hx - ignore_x, hy - ignore_y) < ignore_r:
            continue
        i = int(math.floor((hx - x0) / res))
        j = int(math.floor((hy - y0) / res))
        if 0 <= i < w and 0 <= j < h and not static_lethal[j, i] and not obstacle[j, i]:
            obstacle[j, i] = True
            if cleared[j, i] == 1:
                cleared[j, i] = 2  # as it was before this scan
                continue
            bounds[0] = min(bounds[0], j)
            bounds[1] = max(bounds[1], j + 1)
            bounds[2] = min(bounds[2], i)
            bounds[3] = max(bounds[3], i + 1)
    for j in range(cj0, cj1 + 1):
        for i in range(ci0, ci1 + 1):
            if cleared[j, i] == 1:
                bounds[0] = min(bounds[0], j)
                bounds[1] = max(bounds[1], j + 1)
                bounds[2] = min(bounds[2], i)
                bounds[3] = max(bounds[3], i + 1)


class Costmap:
    """Static + obstacle + inflation layers over one grid; see the module docstring for conventions."""

    def __init__(
        self,
        static_lethal: np.ndarray,
        unknown: np.ndarray,
        resolution: float,
        origin: tuple[float, float],
        config: CostmapConfig | None = None,
    ) -> None:
        self.config = config or CostmapConfig(resolution_m=resolution)
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.static_lethal = np.ascontiguousarray(static_lethal, dtype=np.bool_)
        self.unknown = np.ascontiguousarray(unknown, dtype=np.bool_) & ~self.static_lethal
        self.obstacle = np.zeros_like(self.static_lethal)
        self.cost: np.ndarray = np.zeros(self.static_lethal.shape, dtype=np.uint8)
        self._pad = int(math.ceil(self.config.inflation_radius_m / self.resolution)) + 2
        cfg = self.config
        self._table = cost_table(
            self._pad, self.resolution, cfg.inscribed_radius_m, cfg.inflation_radius_m, cfg.cost_scaling_factor
        )
        self.reinflate()

    # ---------------------------------------------------------------------------------------- construction

    @staticmethod
    def from_world(world: WorldMap, config: CostmapConfig | None = None) -> Costmap:
        """The static layer of ``world``: its grid as is, or its primitives rasterized at the config's resolution.
        Moving obstacles are not in it (the map does not know them)."""
        cfg = config or CostmapConfig()
        if world.grid is not None and not (world.boxes or world.circles or world.polygons or world.lines):
            g = world.grid
            if abs(g.origin[2]) > 1e-9:
                raise ConfigError(f"map {world.name!r}: costmaps need an axis-aligned grid (origin yaw 0)")
            lethal = g.data >= g.occupied_percent
            unknown = g.data < 0
            if not cfg.track_unknown:
                lethal = lethal | unknown
                unknown = np.zeros_like(unknown)
            return Costmap(lethal, unknown, g.resolution, (g.origin[0], g.origin[1]), _with_res(cfg, g.resolution))
        from hybridnav.sim.config import TargetConfig
        from hybridnav.sim.scene import build_scene

        sc = build_scene(world, cfg.inscribed_radius_m, TargetConfig(), 0.0, 0.0)
        x0, y0, x1, y1 = world.bounds
        res = cfg.resolution_m
        nx = int(math.ceil((x1 - x0) / res))
        ny = int(math.ceil((y1 - y0) / res))
        from hybridnav.sim.clearance import clear_cells

        # a cell is a wall when its centre lies within half a cell of a static solid (exactly half: free)
        occ = ~clear_cells(
            x0, y0, res, nx, ny, 0.5 * res, 1e-9, sc.boxes, sc.circles, sc.segs, sc.polys, sc.grid, sc.gmeta
        )
        return Costmap(occ, np.zeros_like(occ), res, (x0, y0), cfg)

    @staticmethod
    def from_world_at(world: WorldMap, config: CostmapConfig) -> Costmap:
        """:meth:`from_world` at exactly ``config.resolution_m``: a grid map of another resolution is resampled
        over its extent, a cell lethal (unknown) when any grid cell whose centre falls in it is, so that a thin
        wall stays a wall. What scores a map against a world needs its cells at the built map's resolution."""
        cm = Costmap.from_world(world, config)
        res = config.resolution_m
        if abs(cm.resolution - res) <= 1e-9 * res:
            return cm
        h, w = cm.static_lethal.shape
        ny = int(math.ceil(h * cm.resolution / res))
        nx = int(math.ceil(w * cm.resolution / res))
        rows = np.minimum(((np.arange(h) + 0.5) * cm.resolution / res).astype(np.int64), ny - 1)
        cols = np.minimum(((np.arange(w) + 0.5) * cm.resolution / res).astype(np.int64), nx - 1)

        def pooled(mask: np.ndarray) -> np.ndarray:
            out = np.zeros((ny, nx), dtype=np.bool_)
            i, j = np.nonzero(mask)
            out[rows[i], cols[j]] = True
            return out

        lethal = pooled(cm.static_lethal)
        return Costmap(lethal, pooled(cm.unknown) & ~lethal, res, cm.origin, _with_res(config, res))

    @property
    def circumscribed_cost(self) -> int:
        """The cost of a cell at the circumscribed radius from the nearest lethal cell (Nav2's "possibly
        circumscribed" cost): a robot centre on a cheaper cell cannot touch an obstacle at any heading, one on a
        costlier cell needs its footprint checked. INSCRIBED for a circle."""
        cfg = self.config
        r = cfg.circumscribed_radius_m
        if r is None or r <= cfg.inscribed_radius_m:
            return INSCRIBED
        if r > cfg.inflation_radius_m:
            return 0
        return int(math.floor(252.0 * math.exp(-cfg.cost_scaling_factor * (r - cfg.inscribed_radius_m))))

    def copy(self) -> Costmap:
        c = Costmap.__new__(Costmap)
        c.config = self.config
        c.resolution = self.resolution
        c.origin = self.origin
        c.static_lethal = self.static_lethal
        c.unknown = self.unknown
        c.obstacle = self.obstacle.copy()
        c.cost = self.cost.copy()
        c._pad = self._pad
        c._table = self._table
        return c

    # ---------------------------------------------------------------------------------------- geometry

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.cost.shape[0]), int(self.cost.shape[1]))

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """(row j, column i) of the cell holding (x, y) (m); may lie outside the grid."""
        return (
            int(math.floor((y - self.origin[1]) / self.resolution)),
            int(math.floor((x - self.origin[0]) / self.resolution)),
        )

    def cell_to_world(self, j: int, i: int) -> tuple[float, float]:
        """Centre (x, y) (m) of cell (row j, column i)."""
        return (self.origin[0] + (i + 0.5) * self.resolution, self.origin[1] + (j + 0.5) * self.resolution)

    def in_bounds(self, j: int, i: int) -> bool:
        h, w = self.shape
        return 0 <= j < h and 0 <= i < w

    def nearest_free(self, x: float, y: float, radius_m: float) -> tuple[float, float] | None:
        """The centre (m) of the cell nearest (x, y) that is on the map, not a static obstacle and not unknown,
        within ``radius_m``; None if there is none."""
        j, i = self.world_to_cell(x, y)
        r = int(math.ceil(radius_m / self.resolution))
        h, w = self.shape
        j0, j1, i0, i1 = max(0, j - r), min(h, j + r + 1), max(0, i - r), min(w, i + r + 1)
        if j0 >= j1 or i0 >= i1:
            return None
        jj, ii = np.nonzero(~self.static_lethal[j0:j1, i0:i1] & ~self.unknown[j0:j1, i0:i1])
        if jj.size == 0:
            return None
        d = (jj + j0 - j) ** 2 + (ii + i0 - i) ** 2
        k = int(np.argmin(d))
        if d[k] * self.resolution**2 > radius_m**2:
            return None
        return self.cell_to_world(int(jj[k] + j0), int(ii[k] + i0))

    def cost_at(self, xy: np.ndarray) -> np.ndarray:
        """Cost (uint8) at points (..., 2) in metres; points off the map read LETHAL."""
        xy = np.asarray(xy, dtype=np.float64)
        i = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        j = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        h, w = self.shape
        inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
        out = np.full(xy.shape[:-1], LETHAL, dtype=np.uint8)
        out[inside] = self.cost[j[inside], i[inside]]
        return out

    def trajectory_cost(self, points: np.ndarray) -> np.ndarray:
        """Footprint cost along trajectories (K, T, 2): the max cell cost under the (circular) robot's centre,
        which the inflation already widened by the inscribed radius. (K,) uint8."""
        c = self.cost_at(points)
        out: np.ndarray = c.max(axis=-1)
        return out

    # ---------------------------------------------------------------------------------------- layers

    def lethal(self) -> np.ndarray:
        return np.asarray(self.static_lethal | self.obstacle)

    def reinflate(self, window: tuple[int, int, int, int] | None = None) -> None:
        """Recompute the inflation in ``window`` [j0, j1, i0, i1] (whole map when None)."""
        h, w = self.shape
        j0, j1, i0, i1 = window if window is not None else (0, h, 0, w)
        inflate_window(
            self.lethal(), self.unknown, self.cost, max(0, j0), min(h, j1), max(0, i0), min(w, i1), self._pad,
            self._table,
        )  # fmt: skip

    def update_from_scan(
        self,
        pose: Pose2D,
        scan: LaserScan,
        ignore_xy: tuple[float, float] | None = None,
        ignore_radius_m: float = 0.0,
        markable: np.ndarray | None = None,
    ) -> bool:
        """Mark and clear the obstacle layer from a scan taken at ``pose`` (map frame) and re-inflate what
        changed. Beams with ``markable`` False only clear (e.g. hits on tracked moving obstacles). Returns True
        when any cell changed."""
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        a = pose.theta + np.asarray(scan.angles, dtype=np.float64)
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        sx = pose.x + c * scan.origin_x_m - s * scan.origin_y_m  # the LiDAR's position, map frame
        sy = pose.y + s * scan.origin_x_m + c * scan.origin_y_m
        bounds = np.array([1 << 40, -1, 1 << 40, -1], dtype=np.int64)
        ig = ignore_xy or (0.0, 0.0)
        update_obstacle_layer(
            self.obstacle,
            self.static_lethal,
            self.origin[0],
            self.origin[1],
            self.resolution,
            sx,
            sy,
            np.cos(a),
            np.sin(a),
            np.nan_to_num(ranges, nan=np.inf),
            scan.valid(),
            np.ones(len(ranges), dtype=np.bool_) if markable is None else np.asarray(markable, dtype=np.bool_),
            self.config.obstacle_range_m,
            self.config.raytrace_range_m,
            ig[0],
            ig[1],
            ignore_radius_m if ignore_xy else 0.0,
            bounds,
        )
        if bounds[1] < 0:
            return False
        p = self._pad
        self.reinflate((int(bounds[0]) - p, int(bounds[1]) + p, int(bounds[2]) - p, int(bounds[3]) + p))
        return True

    def with_marks(self, points: np.ndarray, radius_m: float = 0.0) -> Costmap:
        """A copy with obstacle-layer marks on the cells within ``radius_m`` of ``points`` (P, 2), m."""
        out = self.copy()
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return out
        res = self.resolution
        r = int(math.ceil(radius_m / res))
        h, w = self.shape
        js, is_ = [], []
        for dj in range(-r, r + 1):
            for di in range(-r, r + 1):
                if (dj * dj + di * di) * res * res <= radius_m * radius_m + 1e-12:
                    j = np.floor((pts[:, 1] - self.origin[1]) / res).astype(np.int64) + dj
                    i = np.floor((pts[:, 0] - self.origin[0]) / res).astype(np.int64) + di
                    ok = (j >= 0) & (j < h) & (i >= 0) & (i < w)
                    js.append(j[ok])
                    is_.append(i[ok])
        jj = np.concatenate(js)
        ii = np.concatenate(is_)
        if len(jj) == 0:
            return out
        out.obstacle[jj, ii] = True
        p = self._pad
        out.reinflate((int(jj.min()) - p, int(jj.max()) + 1 + p, int(ii.min()) - p, int(ii.max()) + 1 + p))
        return out

    def clear_obstacle_layer(self) -> None:
        """Forget everything the scans marked (a recovery behaviour)."""
        if self.obstacle.any():
            self.obstacle[:] = False
            self.reinflate()


def _with_res(cfg: CostmapConfig, res: float) -> CostmapConfig:
    from dataclasses import replace

    return replace(cfg, resolution_m=res)


def free_goal_near(world: WorldMap, goal: tuple[float, float], radius_m: float = 0.5) -> tuple[float, float] | None:
    """The free point of ``world``'s static map nearest ``goal`` (x, y; map frame, m) within ``radius_m``: where a
    person who marked an object that the map holds as an obstacle means the robot to go; None if none is."""
    return Costmap.from_world(world, CostmapConfig()).nearest_free(float(goal[0]), float(goal[1]), radius_m)
