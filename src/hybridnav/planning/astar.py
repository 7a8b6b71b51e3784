"""A* on an 8-connected grid: cost 1 straight, sqrt(2) diagonal, no corner cutting, octile heuristic, binary heap.

On a costmap the step cost is Nav2 Smac 2D's ``step * (1 + cost_multiplier * cost / 252)``; cells at or above
INSCRIBED (253) are blocked, unknown (255) cells are blocked or, with ``allow_unknown``, cost ``unknown_cost``.
With ``cost_multiplier = 0`` on a free/blocked grid the lengths are the Moving AI benchmark's optima.

The search keeps its arrays between queries and stamps them with a query number, so a short query costs what it
expands, not the size of the map.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from hybridnav.geometry import flood8
from hybridnav.planning.costmap import INSCRIBED, LETHAL, NO_INFORMATION, Costmap, PlanningError
from hybridnav.planning.heap import replace_root_indexed, sift_up_indexed
from hybridnav.types import Path

SQRT2 = math.sqrt(2.0)


@njit(cache=True, inline="always")
def _passable(c: int, allow_unknown: bool) -> bool:
    return c < INSCRIBED or (allow_unknown and c == NO_INFORMATION)


@njit(cache=True)
def astar_kernel(
    free: np.ndarray,
    factor: np.ndarray,
    w: int,
    s: int,
    goal: int,
    g: np.ndarray,
    parent: np.ndarray,
    node_sp: np.ndarray,
    query: int,
    hk: np.ndarray,
    hn: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
) -> tuple[float, int]:
    """A* over a flat grid padded with one blocked cell on every side (``w`` = padded width).

    ``free`` (uint8) marks passable cells; ``factor`` multiplies the step cost into a cell (empty: 1). An indexed
    binary heap with decrease-key holds each open cell once; ``node_sp`` packs, per cell, the query number (high
    32 bits) and the heap position + 1 (low bits; 0 = closed), so one load tells seen / open / closed. The octile
    heuristic is scaled by 1 + 1e-7 so that ties go to cells nearer the goal; that bounds the length above the
    optimum by a factor 1 + 1e-7, far inside the benchmark's 1e-5. Returns (cost in cells or -1, expansions);
    ``parent`` then links the path back from ``goal``."""
    hscale = 1.0 + 1e-7
    offs = np.array([1, w, -1, -w, w + 1, w - 1, -w + 1, -w - 1], dtype=np.int64)
    side_a = np.array([0, 0, 0, 0, 1, -1, 1, -1], dtype=np.int64)
    side_b = np.array([0, 0, 0, 0, w, w, -w, -w], dtype=np.int64)
    use_factor = factor.shape[0] > 0
    qs = query << 32
    grow = goal // w
    gcol = goal - grow * w
    g[s] = 0.0
    parent[s] = -1
    j = s // w
    i = s - j * w
    dx = abs(i - gcol)
    dy = abs(j - grow)
    hk[0] = ((dx + dy) + (SQRT2 - 2.0) * min(dx, dy)) * hscale
    hn[0] = s
    node_sp[s] = qs | 1
    size = 1
    exp = 0
    while size > 0:
        node = hn[0]
        node_sp[node] = qs  # closed
        size -= 1
        replace_root_indexed(hk, hn, size, node_sp, qs)
        exp += 1
        if node == goal:
            return g[node], exp
        g0 = g[node]
        for d in range(8):
            nb = node + offs[d]
            if free[nb] == 0:
                continue
            step = 1.0
            if d >= 4:
                # no corner cutting: both side cells must be passable
                if free[node + side_a[d]] == 0 or free[node + side_b[d]] == 0:
                    continue
                step = SQRT2
            if use_factor:
                step *= factor[nb]
            ng = g0 + step
            sp = node_sp[nb]
            if (sp >> 32) == query:
                k = (sp & 0xFFFFFFFF) - 1
                if k < 0 or ng >= g[nb]:
                    continue
                hval = hk[k] - g[nb]
            else:
                dx = abs(cols[nb] - gcol)
                dy = abs(rows[nb] - grow)
                hval = ((dx + dy) + (SQRT2 - 2.0) * min(dx, dy)) * hscale
                k = size
                size += 1
            g[nb] = ng
            parent[nb] = node
            sift_up_indexed(hk, hn, k, ng + hval, nb, node_sp, qs)
    return -1.0, exp


@njit(cache=True)
def prepare_grid(
    cost: np.ndarray,
    allow_unknown: bool,
    cost_multiplier: float,
    unknown_cost: float,
    free: np.ndarray,
    factor: np.ndarray,
) -> None:
    """Fill the padded flat ``free`` (and ``factor`` when the multiplier is > 0) from a cost grid."""
    h, w = cost.shape
    pw = w + 2
    free[:] = 0
    for j in range(h):
        for i in range(w):
            c = cost[j, i]
            k = (j + 1) * pw + i + 1
            if _passable(c, allow_unknown):
                free[k] = 1
                if factor.shape[0] > 0:
                    cc = unknown_cost if c == NO_INFORMATION else float(c)
                    factor[k] = 1.0 + cost_multiplier * cc / 252.0


def reachable_from(cost: np.ndarray, sj: int, si: int, allow_unknown: bool) -> np.ndarray:
    """Cells reachable from (sj, si) under the same moves as the search (8-connected, no corner cutting)."""
    passable = (cost < INSCRIBED) | (allow_unknown & (cost == NO_INFORMATION))
    return flood8(passable, sj, si, corners=True)


@njit(cache=True)
def segment_max_cost(cost: np.ndarray, x0: float, y0: float, x1: float, y1: float, step: float) -> int:
    """The largest cost under a straight segment between two points given in cell units."""
    n = int(math.ceil(math.hypot(x1 - x0, y1 - y0) / step)) + 1
    h, w = cost.shape
    best = 0
    for k in range(n + 1):
        t = k / n
        i = int(math.floor(x0 + t * (x1 - x0)))
        j = int(math.floor(y0 + t * (y1 - y0)))
        if i < 0 or j < 0 or i >= w or j >= h:
            return LETHAL
        best = max(best, int(cost[j, i]))
    return best


@njit(cache=True)
def trace_path(parent: np.ndarray, goal: int) -> np.ndarray:
    """Flat cell indices from the search's start to ``goal``, following ``parent`` links."""
    n = 1
    node = goal
    while parent[node] >= 0:
        node = parent[node]
        n += 1
    out = np.empty(n, dtype=np.int64)
    node = goal
    for k in range(n - 1, -1, -1):
        out[k] = node
        node = parent[node]
    return out


@dataclass(frozen=True)
class PlanResult:
    """The outcome of a query: ``path`` (None when there is none), ``reason`` why not, search statistics."""

    path: Path | None
    reason: str
    expansions: int
    time_s: float
    goal_cell: tuple[int, int] | None = None

    @property
    def ok(self) -> bool:
        return self.path is not None


class GridAStar:
    """A* on a cost grid (uint8, ROS costs), reusing its work arrays between queries on grids of one size."""

    def __init__(self, cost_multiplier: float = 2.0, allow_unknown: bool = False, unknown_cost: float = 0.0) -> None:
        self.cost_multiplier = float(cost_multiplier)
        self.allow_unknown = bool(allow_unknown)
        self.unknown_cost = float(unknown_cost)
        self._shape: tuple[int, int] | None = None
        self._query = 0
        self._prepared: tuple[int, int] | None = None

    def _workspace(self, shape: tuple[int, int]) -> None:
        if self._shape != shape:
            n = (shape[0] + 2) * (shape[1] + 2)
            self._g = np.zeros(n)
            self._parent = np.zeros(n, dtype=np.int64)
            self._sp = np.zeros(n, dtype=np.int64)
            self._hk = np.empty(n)
            self._hn = np.empty(n, dtype=np.int64)
            self._free = np.zeros(n, dtype=np.uint8)
            # row and column of every padded cell, so the heuristic needs no integer division
            self._rows = (np.arange(n, dtype=np.int32) // (shape[1] + 2)).astype(np.int32)
            self._cols = (np.arange(n, dtype=np.int32) % (shape[1] + 2)).astype(np.int32)
            self._factor = np.ones(n) if self.cost_multiplier > 0 else np.zeros(0)
            self._shape = shape
            self._query = 0
            self._prepared = None

    def search(
        self, cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int], same_grid: bool = False
    ) -> tuple[float, int, np.ndarray]:
        """(cost in cells or -1, expansions, path as flat cell indices (of ``cost``) from start to goal) between
        (row, col)s. ``same_grid``: ``cost`` is unchanged since the last search (skips re-reading it)."""
        cost = np.ascontiguousarray(cost, dtype=np.uint8)
        h, w = int(cost.shape[0]), int(cost.shape[1])
        self._workspace((h, w))
        key = (id(cost), h * w)
        if not (same_grid and self._prepared == key):
            prepare_grid(cost, self.allow_unknown, self.cost_multiplier, self.unknown_cost, self._free, self._factor)
            self._prepared = key
        self._query += 1
        pw = w + 2
        s = (start[0] + 1) * pw + start[1] + 1
        gl = (goal[0] + 1) * pw + goal[1] + 1
        length, exp = astar_kernel(
            self._free,
            self._factor,
            pw,
            s,
            gl,
            self._g,
            self._parent,
            self._sp,
            self._query,
            self._hk,
            self._hn,
            self._rows,
            self._cols,
        )
        if length < 0:
            return -1.0, int(exp), np.zeros(0, dtype=np.int64)
        padded = trace_path(self._parent, gl)
        rows = padded // pw - 1
        cols = padded % pw - 1
        return float(length), int(exp), rows * w + cols


def escape_start(cost: np.ndarray, sj: int, si: int, radius_cells: float) -> np.ndarray:
    """A copy of ``cost`` with the inscribed (not lethal, not unknown) cells within ``radius_cells`` + 1 of the
    start cell (``sj``, ``si``) set just below inscribed, so that a search can leave the inscribed zone."""
    out = cost.copy()
    r = int(math.ceil(radius_cells)) + 1
    j0, j1 = max(0, sj - r), min(cost.shape[0], sj + r + 1)
    i0, i1 = max(0, si - r), min(cost.shape[1], si + r + 1)
    jj, ii = np.mgrid[j0:j1, i0:i1]
    win = out[j0:j1, i0:i1]
    opened = ((jj - sj) ** 2 + (ii - si) ** 2 <= r * r) & (win >= INSCRIBED) & (win != LETHAL) & (win != NO_INFORMATION)
    win[opened] = INSCRIBED - 1
    out[sj, si] = INSCRIBED - 1
    return out


class AStarPlanner:
    """Global planner on a :class:`Costmap` (map frame, metres).

    ``goal_tolerance_m``: when the goal cell is blocked or unreachable, plan to the reachable cell nearest to the
    goal within this radius. ``smooth``: shortcut the grid path by line of sight where that does not bring it
    closer to obstacles than the grid path was (max cost under the shortcut <= max cost of what it replaces).
    """

    def __init__(
        self,
        cost_multiplier: float = 2.0,
        allow_unknown: bool = False,
        goal_tolerance_m: float = 0.0,
        smooth: bool = True,
    ) -> None:
        self.search = GridAStar(cost_multiplier, allow_unknown)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.smooth = smooth

    def _check_cell(self, cm: Costmap, x: float, y: float, what: str) -> tuple[int, int]:
        if not (math.isfinite(x) and math.isfinite(y)):
            raise PlanningError(f"{what} ({x}, {y}) is not finite")
        j, i = cm.world_to_cell(x, y)
        if not cm.in_bounds(j, i):
            x0, y0 = cm.origin
            h, w = cm.shape
            raise PlanningError(
                f"{what} ({x:.3f}, {y:.3f}) is off the map, which spans x {x0:.2f}..{x0 + w * cm.resolution:.2f}, "
                f"y {y0:.2f}..{y0 + h * cm.resolution:.2f} m"
            )
        return j, i

    def plan(self, cm: Costmap, start: tuple[float, float], goal: tuple[float, float]) -> PlanResult:
        """A path from ``start`` to ``goal`` (x, y in m). Raises :class:`PlanningError` for a start or goal off
        the map, a start in a lethal cell, or a goal in a blocked cell without tolerance; returns a result with
        ``path=None`` when no path exists."""
        t0 = time.perf_counter()
        sj, si = self._check_cell(cm, *start, "start")
        gj, gi = self._check_cell(cm, *goal, "goal")
        cost: np.ndarray = cm.cost
        if cost[sj, si] == LETHAL:
            raise PlanningError(f"start ({start[0]:.3f}, {start[1]:.3f}) is in a lethal cell (row {sj}, col {si})")
        start_cost = int(cost[sj, si])
        if start_cost >= INSCRIBED and start_cost != NO_INFORMATION:
            # the estimated start is within the inscribed radius of an obstacle (a localization error, or a
            # controller that cut a corner): open the non-lethal cells within that radius of it, so that the
            # path first leads out of the inscribed zone instead of there being none (which left the robot
            # recovering on the spot until the episode ended)
            cost = escape_start(cost, sj, si, cm.config.inscribed_radius_m / cm.resolution)
        goal_blocked = not (cost[gj, gi] < INSCRIBED or (self.search.allow_unknown and cost[gj, gi] == NO_INFORMATION))
        if goal_blocked and self.goal_tolerance_m <= 0:
            raise PlanningError(
                f"goal ({goal[0]:.3f}, {goal[1]:.3f}) is in a blocked cell (row {gj}, col {gi}, cost "
                f"{int(cost[gj, gi])}); move it or set a goal tolerance"
            )
        target = (gj, gi)
        expansions = 0
        if not goal_blocked:
            length, expansions, cells = self.search.search(cost, (sj, si), target)
        else:
            cells = np.zeros(0, dtype=np.int64)
        if len(cells) == 0 and self.goal_tolerance_m > 0:
            alt = self._nearest_reachable(cm, cost, (sj, si), goal)
            if alt is None:
                return PlanResult(
                    None,
                    f"no reachable cell within {self.goal_tolerance_m} m of the goal",
                    expansions,
                    time.perf_counter() - t0,
                )
            target = alt
            length, exp2, cells = self.search.search(cost, (sj, si), target)
            expansions += exp2
        if len(cells) == 0:
            return PlanResult(
                None, "no path: the goal is not connected to the start", expansions, time.perf_counter() - t0
            )
        w = cost.shape[1]
        js = cells // w
        is_ = cells % w
        pts = np.stack([cm.origin[0] + (is_ + 0.5) * cm.resolution, cm.origin[1] + (js + 0.5) * cm.resolution], 1)
        pts[0] = start
        if target == (gj, gi):
            pts[-1] = goal
        if self.smooth and len(pts) > 2:
            # shortcut from where the path leaves the inscribed zone: a start inside it would otherwise allow
            # shortcuts that run along obstacles at the inscribed distance
            inside = cm.cost_at(pts) >= INSCRIBED
            k = int(np.argmin(inside)) if not inside.all() else 0
            pts = np.concatenate([pts[:k], shortcut(pts[k:], cm)]) if len(pts) - k > 2 else pts
        return PlanResult(
            Path(pts, cost=length, expansions=expansions), "", expansions, time.perf_counter() - t0, target
        )

    def _nearest_reachable(
        self, cm: Costmap, cost: np.ndarray, start: tuple[int, int], goal: tuple[float, float]
    ) -> tuple[int, int] | None:
        reach = reachable_from(cost, start[0], start[1], self.search.allow_unknown)
        r = int(math.ceil(self.goal_tolerance_m / cm.resolution))
        gj, gi = cm.world_to_cell(*goal)
        h, w = cm.shape
        j0, j1 = max(0, gj - r), min(h, gj + r + 1)
        i0, i1 = max(0, gi - r), min(w, gi + r + 1)
        sub = reach[j0:j1, i0:i1]
        if not sub.any():
            return None
        jj, ii = np.nonzero(sub)
        cx = cm.origin[0] + (ii + i0 + 0.5) * cm.resolution
        cy = cm.origin[1] + (jj + j0 + 0.5) * cm.resolution
        d = np.hypot(cx - goal[0], cy - goal[1])
        k = int(np.argmin(d))
        if d[k] > self.goal_tolerance_m + cm.resolution:
            return None
        return int(jj[k] + j0), int(ii[k] + i0)


def shortcut(points: np.ndarray, cm: Costmap) -> np.ndarray:
    """Greedy line-of-sight shortcutting that keeps clearance: from each kept point jump to the farthest later
    point whose straight segment crosses no cell costlier than the worst cell of the path it replaces."""
    res = cm.resolution
    cells = (points - np.array(cm.origin)) / res
    cpath = cm.cost_at(points).astype(np.int64)
    # worst cost along each original sub-path, including the cells between consecutive points
    seg_cost = np.array(
        [
            segment_max_cost(cm.cost, cells[k, 0], cells[k, 1], cells[k + 1, 0], cells[k + 1, 1], 0.5)
            for k in range(len(points) - 1)
        ]
    )
    out = [points[0]]
    i = 0
    n = len(points)
    while i < n - 1:
        best = i + 1
        worst = max(int(cpath[i]), int(seg_cost[i]))
        for j in range(i + 2, n):
            worst = max(worst, int(seg_cost[j - 1]))
            if segment_max_cost(cm.cost, cells[i, 0], cells[i, 1], cells[j, 0], cells[j, 1], 0.5) <= worst:
                best = j
            elif j - i > 400:
                break
        out.append(points[best])
        i = best
    return np.array(out)


def densify(points: np.ndarray, step: float) -> np.ndarray:
    """The polyline ``points`` (P, 2) resampled so consecutive points are at most ``step`` apart (ends kept)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if len(pts) < 2:
        return pts
    out: np.ndarray = _densify(pts, float(step))
    return out


@njit(cache=True)
def _densify(points: np.ndarray, step: float) -> np.ndarray:
    m = points.shape[0]
    counts = np.empty(m - 1, dtype=np.int64)
    total = 1
    for q in range(m - 1):
        seg = math.hypot(points[q + 1, 0] - points[q, 0], points[q + 1, 1] - points[q, 1])
        counts[q] = max(1, int(math.ceil(seg / step)))
        total += counts[q]
    out = np.empty((total, 2))
    k = 0
    for q in range(m - 1):
        n = counts[q]
        for t in range(n):
            u = t / n
            out[k, 0] = points[q, 0] + u * (points[q + 1, 0] - points[q, 0])
            out[k, 1] = points[q, 1] + u * (points[q + 1, 1] - points[q, 1])
            k += 1
    out[k, 0] = points[m - 1, 0]
    out[k, 1] = points[m - 1, 1]
    return out


def movingai_cost_grid(passable: np.ndarray) -> np.ndarray:
    """A cost grid (0 free, 254 lethal) for a plain free/blocked grid."""
    return np.where(passable, 0, LETHAL).astype(np.uint8)


@njit(cache=True)
def path_ahead_blocked(
    path: np.ndarray, px: float, py: float, lookahead: float, cost: np.ndarray, ox: float, oy: float, res: float
) -> bool:
    """Whether the next ``lookahead`` (m) of ``path`` (P >= 2, 2; map frame, m) from its point nearest (px, py),
    resampled every half cell, crosses an inscribed or lethal cell of the grid ``cost`` (origin (ox, oy), ``res``
    m per cell; off the grid counts as lethal); its first point (where the robot is) is not checked, and a robot
    nearest the path's last point has nothing ahead."""
    m = path.shape[0]
    k, best = 0, math.inf
    for q in range(m):
        d = math.hypot(path[q, 0] - px, path[q, 1] - py)
        if d < best:
            k, best = q, d
    # the points of the path from k whose distance along it is within the lookahead (at least two)
    cum, n = 0.0, 1
    for q in range(k + 1, m):
        cum += math.hypot(path[q, 0] - path[q - 1, 0], path[q, 1] - path[q - 1, 1])
        if cum > lookahead:
            break
        n += 1
    n = min(max(n, 2), m - k)
    if n < 2:
        return False  # the robot is at the path's last point: nothing ahead
    dense = _densify(path[k : k + n], 0.5 * res)
    h, w = cost.shape
    for q in range(1, dense.shape[0]):
        i = int(math.floor((dense[q, 0] - ox) / res))
        j = int(math.floor((dense[q, 1] - oy) / res))
        if not (0 <= i < w and 0 <= j < h):
            return True
        c = cost[j, i]
        if c >= 253 and c != 255:
            return True
    return False
