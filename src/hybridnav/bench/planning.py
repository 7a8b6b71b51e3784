"""``hybridnav bench astar`` and ``hybridnav bench dwa``.

astar: the same Moving AI queries for our A*, ``pyastar2d`` (C++; it charges a diagonal like a straight move, so
compare time, not length) and ``pathfinding`` (pure Python, ``DiagonalMovement.only_when_no_obstacle``: the same
problem as ours). Each query is timed alone (median over queries); our lengths are checked against the scenarios.
``pathfinding`` is slow, so it runs a subset, and its ratio is taken against our time on that same subset.

dwa: one control cycle (dynamic window 20 x 40, 1.5 s rollouts, all critics, the wavefront maps) of our DWA,
against the same cycle with the per-sample Python reference of the critics, which a test holds equal.
"""

from __future__ import annotations

import math
import pathlib
import statistics
import time
from typing import Any

import numpy as np

from hybridnav.planning.astar import GridAStar, movingai_cost_grid
from hybridnav.planning.movingai import read_passable, read_scenarios

ASTAR_MAPS = ("32room_000", "maze-400-4", "den520d")


def default_movingai_dir() -> pathlib.Path:
    """The Moving AI maps of a source checkout (``tests/data/movingai`` of the repository this file is in)."""
    here = pathlib.Path(__file__).resolve()
    for up in here.parents:
        cand = up / "tests" / "data" / "movingai"
        if cand.is_dir():
            return cand
    raise FileNotFoundError(
        "no Moving AI maps found: pass --data DIR (a folder of .map + .map.scen files; a source checkout of "
        "hybridnav has them in tests/data/movingai)"
    )


def _pick(scen: list[Any], n: int) -> list[Any]:
    if len(scen) <= n:
        return scen
    idx = np.linspace(0, len(scen) - 1, n).round().astype(int)
    return [scen[i] for i in idx]


def bench_astar(
    data_dir: pathlib.Path | None = None, queries: int = 200, slow_queries: int = 15, progress: Any = None
) -> list[dict[str, Any]]:
    data_dir = data_dir or default_movingai_dir()
    records: list[dict[str, Any]] = []
    try:
        import pyastar2d
    except ImportError:  # pragma: no cover - optional
        pyastar2d = None
    try:
        from pathfinding.core.diagonal_movement import DiagonalMovement
        from pathfinding.core.grid import Grid
        from pathfinding.finder.a_star import AStarFinder
    except ImportError:  # pragma: no cover - optional
        Grid = None
    for name in ASTAR_MAPS:
        passable = read_passable(data_dir / f"{name}.map")
        cost = movingai_cost_grid(passable)
        scen = _pick(read_scenarios(data_dir / f"{name}.map.scen"), queries)
        ours = GridAStar(cost_multiplier=0.0)
        ours.search(cost, (scen[0].start[1], scen[0].start[0]), (scen[0].goal[1], scen[0].goal[0]))  # warm-up
        times, errs = [], []
        for s in scen:
            t0 = time.perf_counter()
            length, _, _ = ours.search(cost, (s.start[1], s.start[0]), (s.goal[1], s.goal[0]), same_grid=True)
            times.append(time.perf_counter() - t0)
            errs.append(abs(length - s.optimal) / max(s.optimal, 1.0))
        sub = _pick(scen, slow_queries)
        sub_ids = {id(s) for s in sub}
        ours_sub = [t for s, t in zip(scen, times, strict=True) if id(s) in sub_ids]
        rec = {
            "planner": "hybridnav",
            "map": name,
            "queries": len(scen),
            "median_ms": 1e3 * statistics.median(times),
            "max_rel_length_error": float(max(errs)),
            "median_ms_on_pathfinding_subset": 1e3 * statistics.median(ours_sub),
        }
        records.append(rec)
        if progress:
            progress(rec)
        if pyastar2d is not None:
            weights = np.where(passable, 1.0, np.inf).astype(np.float32)
            pyastar2d.astar_path(
                weights, (scen[0].start[1], scen[0].start[0]), (scen[0].goal[1], scen[0].goal[0]), allow_diagonal=True
            )
            pt = []
            for s in scen:
                t0 = time.perf_counter()
                pyastar2d.astar_path(weights, (s.start[1], s.start[0]), (s.goal[1], s.goal[0]), allow_diagonal=True)
                pt.append(time.perf_counter() - t0)
            rec = {"planner": "pyastar2d", "map": name, "queries": len(scen), "median_ms": 1e3 * statistics.median(pt)}
            records.append(rec)
            if progress:
                progress(rec)
        if Grid is not None:
            grid = Grid(matrix=passable.astype(np.int64).tolist())
            finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle)
            pf, pf_err = [], []
            for s in sub:
                grid.cleanup()
                t0 = time.perf_counter()
                path, _ = finder.find_path(grid.node(*s.start), grid.node(*s.goal), grid)
                pf.append(time.perf_counter() - t0)
                pts = np.array([(n.x, n.y) for n in path], dtype=float)
                plen = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0
                pf_err.append(abs(plen - s.optimal) / max(s.optimal, 1.0))
            rec = {
                "planner": "pathfinding",
                "map": name,
                "queries": len(sub),
                "median_ms": 1e3 * statistics.median(pf),
                "max_rel_length_error": float(max(pf_err)),
            }
            records.append(rec)
            if progress:
                progress(rec)
    return records


def dwa_case() -> tuple[Any, Any, Any, Any]:
    """A representative cycle: map 2, robot between the cylinders, a path across, a scan's obstacles marked."""
    from hybridnav.planning.astar import AStarPlanner
    from hybridnav.planning.costmap import Costmap
    from hybridnav.planning.dwa import DWAPlanner
    from hybridnav.types import LaserScan, Pose2D, Twist
    from hybridnav.world.registry import load_map

    cm = Costmap.from_world(load_map("map2"))
    rng = np.random.default_rng(0)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    cm.update_from_scan(Pose2D(-1.5, -1.5, 0.0), LaserScan(rng.uniform(0.6, 3.4, 360), angles, 0.12, 3.5))
    res = AStarPlanner(goal_tolerance_m=0.4).plan(cm, (-1.8, -0.2), (1.8, 0.3))
    assert res.path is not None
    return DWAPlanner(), Pose2D(-1.8, -0.2, 0.3), Twist(0.15, 0.2), (res.path.points, cm)


def bench_dwa(cycles: int = 1000, reference_cycles: int = 30) -> dict[str, Any]:
    from hybridnav.planning.dwa import dynamic_window
    from hybridnav.planning.reference import score_samples_reference

    dwa, pose, twist, (path, cm) = dwa_case()
    dwa.command(pose, twist, path, cm)  # warm-up
    ours = []
    for _ in range(cycles):
        dwa.reset()
        t0 = time.perf_counter()
        dwa.command(pose, twist, path, cm)
        ours.append(time.perf_counter() - t0)
    ref = []
    cfg = dwa.config
    for _ in range(reference_cycles):
        t0 = time.perf_counter()
        vs, ws = dynamic_window(cfg, twist.v, twist.w)
        path_map, goal_map, j0, i0, _ = dwa.prepare(pose, path, cm)
        costs = score_samples_reference(
            pose,
            vs,
            ws,
            int(round(cfg.sim_time_s / cfg.sim_step_s)),
            cfg.sim_step_s,
            cm,
            path_map,
            goal_map,
            j0,
            i0,
            dwa.weights(),
            np.zeros(4),
            np.zeros((0, 5)),
        )
        int(np.argmin(np.where(costs >= 0, costs, np.inf)))
        ref.append(time.perf_counter() - t0)
    m, r = statistics.median(ours), statistics.median(ref)
    return {
        "case": "dwa",
        "samples": cfg.vx_samples * cfg.vth_samples,
        "sim_time_s": cfg.sim_time_s,
        "median_ms": 1e3 * m,
        "reference_median_ms": 1e3 * r,
        "speedup": r / m,
        "cycles": cycles,
        "reference_cycles": reference_cycles,
    }
