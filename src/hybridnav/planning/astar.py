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

from hybridnav.planning.costmap import INSCRIBED, LETHAL, NO_INFORMATION, Costmap, PlanningError
from hybridnav.types import Path

SQRT2 = math.sqrt(2.0)


@njit(cache=True, inline="always")
def _octile(j: int, i: int, gj: int, gi: int) -> float:
    dx = abs(i - gi)
    dy = abs(j - gj)
    return (dx + dy) + (SQRT2 - 2.0) * min(dx, dy)


@njit(cache=True, inline="always")
def _passable(c: int, allow_unknown: bool) -> bool:
    return c < INSCRIBED or (allow_unknown and c == NO_INFORMATION)


@njit(cache=True)
def astar_kernel(
    cost: np.ndarray,
    sj: int,
    si: int,
    gj: int,
    gi: int,
    cost_multiplier: float,
    allow_unknown: bool,
    unknown_cost: float,
    g: np.ndarray,
    parent: np.ndarray,
    stamp: np.ndarray,
    closed: np.ndarray,
    query: int,
    heap_f: np.ndarray,
    heap_g: np.ndarray,
    heap_n: np.ndarray,
) -> tuple[float, int, np.ndarray, np.ndarray, np.ndarray]:
    """Search from (sj, si) to (gj, gi). Returns (path cost in cells or -1, expansions, and the heap arrays,
    which may have grown). ``parent`` then links the path back from the goal."""
    h, w = cost.shape
    n_cells = h * w
    s = sj * w + si
    goal = gj * w + gi
    stamp[s] = query
    g[s] = 0.0
    parent[s] = -1
    size = 0
    heap_f[0] = _octile(sj, si, gj, gi)
    heap_g[0] = 0.0
    heap_n[0] = s
    size = 1
    expansions = 0
    dj = (0, 1, 0, -1, 1, 1, -1, -1)
    di = (1, 0, -1, 0, 1, -1, 1, -1)
    while size > 0:
        # pop the smallest f (ties: the larger g first)
        g0 = heap_g[0]
        node = heap_n[0]
        size -= 1
        if size > 0:
            lf = heap_f[size]
            lg = heap_g[size]
            ln = heap_n[size]
            k = 0
            while True:
                c1 = 2 * k + 1
                if c1 >= size:
                    break
                c2 = c1 + 1
                m = c1
                if c2 < size and (heap_f[c2] < heap_f[c1] or (heap_f[c2] == heap_f[c1] and heap_g[c2] > heap_g[c1])):
                    m = c2
                if heap_f[m] < lf or (heap_f[m] == lf and heap_g[m] > lg):
                    heap_f[k] = heap_f[m]
                    heap_g[k] = heap_g[m]
                    heap_n[k] = heap_n[m]
                    k = m
                else:
                    break
            heap_f[k] = lf
            heap_g[k] = lg
            heap_n[k] = ln
        if closed[node] == query:
            continue
        if g0 > g[node]:
            continue
        closed[node] = query
        expansions += 1
        if node == goal:
            return g0, expansions, heap_f, heap_g, heap_n
        j = node // w
        i = node - j * w
        for d in range(8):
            nj = j + dj[d]
            ni = i + di[d]
            if nj < 0 or nj >= h or ni < 0 or ni >= w:
                continue
            c = cost[nj, ni]
            if not _passable(c, allow_unknown):
                continue
            step = 1.0
            if d >= 4:
                # no corner cutting: both side cells must be passable
                if not _passable(cost[j, ni], allow_unknown) or not _passable(cost[nj, i], allow_unknown):
                    continue
                step = SQRT2
            cc = unknown_cost if c == NO_INFORMATION else float(c)
            if cost_multiplier > 0.0:
                step = step * (1.0 + cost_multiplier * cc / 252.0)
            nb = nj * w + ni
            ng = g0 + step
            if stamp[nb] == query and (closed[nb] == query or ng >= g[nb]):
                continue
            stamp[nb] = query
            g[nb] = ng
            parent[nb] = node
            nf = ng + _octile(nj, ni, gj, gi)
            if size >= heap_f.shape[0]:
                cap = min(2 * heap_f.shape[0], 8 * n_cells + 8)
                nf_ = np.empty(cap)
                ng_ = np.empty(cap)
                nn_ = np.empty(cap, dtype=np.int64)
                nf_[:size] = heap_f[:size]
                ng_[:size] = heap_g[:size]
                nn_[:size] = heap_n[:size]
                heap_f = nf_
                heap_g = ng_
                heap_n = nn_
            k = size
            size += 1
            while k > 0:
                p = (k - 1) // 2
                if nf < heap_f[p] or (nf == heap_f[p] and ng > heap_g[p]):
                    heap_f[k] = heap_f[p]
                    heap_g[k] = heap_g[p]
                    heap_n[k] = heap_n[p]
                    k = p
                else:
                    break
            heap_f[k] = nf
            heap_g[k] = ng
            heap_n[k] = nb
    return -1.0, expansions, heap_f, heap_g, heap_n


@njit(cache=True)
def reachable_from(cost: np.ndarray, sj: int, si: int, allow_unknown: bool) -> np.ndarray:
    """Cells reachable from (sj, si) under the same moves as the search (8-connected, no corner cutting)."""
    h, w = cost.shape
    seen = np.zeros((h, w), dtype=np.bool_)
    stack = np.empty(h * w, dtype=np.int64)
    top = 0
    stack[top] = sj * w + si
    top += 1
    seen[sj, si] = True
    while top > 0:
        top -= 1
        node = stack[top]
        j = node // w
        i = node - j * w
        for dj in range(-1, 2):
            for di in range(-1, 2):
                nj = j + dj
                ni = i + di
                if (dj == 0 and di == 0) or nj < 0 or nj >= h or ni < 0 or ni >= w or seen[nj, ni]:
                    continue
                if not _passable(cost[nj, ni], allow_unknown):
                    continue
                if (
                    dj != 0
                    and di != 0
                    and (not _passable(cost[j, ni], allow_unknown) or not _passable(cost[nj, i], allow_unknown))
                ):
                    continue
                seen[nj, ni] = True
                stack[top] = nj * w + ni
                top += 1
    return seen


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

    def _workspace(self, shape: tuple[int, int]) -> None:
        if self._shape != shape:
            n = shape[0] * shape[1]
            self._g = np.zeros(n)
            self._parent = np.zeros(n, dtype=np.int64)
            self._stamp = np.zeros(n, dtype=np.int64)
            self._closed = np.zeros(n, dtype=np.int64)
            cap = max(1024, n // 8)
            self._hf = np.empty(cap)
            self._hg = np.empty(cap)
            self._hn = np.empty(cap, dtype=np.int64)
            self._shape = shape
            self._query = 0

    def search(self, cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> tuple[float, int, list[int]]:
        """(cost in cells or -1, expansions, path as flat cell indices from start to goal) between (row, col)s."""
        cost = np.ascontiguousarray(cost, dtype=np.uint8)
        self._workspace((int(cost.shape[0]), int(cost.shape[1])))
        self._query += 1
        length, exp, self._hf, self._hg, self._hn = astar_kernel(
            cost,
            start[0],
            start[1],
            goal[0],
            goal[1],
            self.cost_multiplier,
            self.allow_unknown,
            self.unknown_cost,
            self._g,
            self._parent,
            self._stamp,
            self._closed,
            self._query,
            self._hf,
            self._hg,
            self._hn,
        )
        if length < 0:
            return -1.0, int(exp), []
        w = cost.shape[1]
        node = goal[0] * w + goal[1]
        cells = [node]
        while self._parent[node] >= 0:
            node = int(self._parent[node])
            cells.append(node)
        return float(length), int(exp), cells[::-1]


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
            # the estimated start is within the inscribed radius of an obstacle: search from it anyway
            cost = cost.copy()
            cost[sj, si] = INSCRIBED - 1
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
            cells = []
        if not cells and self.goal_tolerance_m > 0:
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
        if not cells:
            return PlanResult(
                None, "no path: the goal is not connected to the start", expansions, time.perf_counter() - t0
            )
        w = cost.shape[1]
        js = np.array([c // w for c in cells])
        is_ = np.array([c % w for c in cells])
        pts = np.stack([cm.origin[0] + (is_ + 0.5) * cm.resolution, cm.origin[1] + (js + 0.5) * cm.resolution], 1)
        pts[0] = start
        if target == (gj, gi):
            pts[-1] = goal
        if self.smooth and len(pts) > 2:
            pts = shortcut(pts, cm)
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
    if len(points) < 2:
        return np.asarray(points, dtype=np.float64)
    seg = np.hypot(*np.diff(points, axis=0).T)
    n = np.maximum(1, np.ceil(seg / step).astype(np.int64))
    parts = [np.linspace(points[q], points[q + 1], int(n[q]), endpoint=False) for q in range(len(points) - 1)]
    return np.concatenate([*parts, points[-1:]])


def movingai_cost_grid(passable: np.ndarray) -> np.ndarray:
    """A cost grid (0 free, 254 lethal) for a plain free/blocked grid."""
    return np.where(passable, 0, LETHAL).astype(np.uint8)
