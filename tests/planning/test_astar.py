"""A* against the Moving AI benchmark's optimal lengths, and the costmap planner's behaviour."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from hybridnav.planning.astar import AStarPlanner, GridAStar, densify, movingai_cost_grid
from hybridnav.planning.costmap import INSCRIBED, Costmap, CostmapConfig, PlanningError
from hybridnav.planning.movingai import read_passable, read_scenarios
from hybridnav.world.registry import load_map

MAPS = [
    "arena",
    "den312d",
    "den520d",
    "lak303d",
    "ht_chantry",
    "16room_000",
    "32room_000",
    "room-100-10",
    "room-400-40",
    "maze-100-1",
    "maze-400-4",
]


def check_map(test_data: pathlib.Path, name: str, every: int) -> int:
    base = test_data / "movingai"
    cost = movingai_cost_grid(read_passable(base / f"{name}.map"))
    scen = read_scenarios(base / f"{name}.map.scen")
    assert scen and (scen[0].height, scen[0].width) == cost.shape
    astar = GridAStar(cost_multiplier=0.0)
    picked = scen[::every] + scen[-3:]  # an even spread plus the longest
    for s in picked:
        length, _, cells = astar.search(cost, (s.start[1], s.start[0]), (s.goal[1], s.goal[0]), same_grid=True)
        assert length >= 0, f"{name}: no path for {s}"
        assert abs(length - s.optimal) <= 1e-5 * max(1.0, s.optimal), (name, s, length)
        # the returned cells form a legal path: 8-connected, no corner cutting, through free cells
        w = cost.shape[1]
        js, is_ = cells // w, cells % w
        assert np.all(cost[js, is_] == 0)
        dj, di = np.diff(js), np.diff(is_)
        assert np.all((np.abs(dj) <= 1) & (np.abs(di) <= 1) & ((dj != 0) | (di != 0)))
        diag = (dj != 0) & (di != 0)
        assert np.all(cost[js[:-1][diag], is_[:-1][diag] + di[diag]] == 0)
        assert np.all(cost[js[:-1][diag] + dj[diag], is_[:-1][diag]] == 0)
        steps = np.where(diag, math.sqrt(2), 1.0).sum()
        assert steps == pytest.approx(length, abs=1e-9)
    return len(picked)


@pytest.mark.parametrize("name", MAPS)
def test_astar_is_optimal_on_a_sample_of_movingai(test_data: pathlib.Path, name: str) -> None:
    assert check_map(test_data, name, every=37) >= 5


@pytest.mark.slow
@pytest.mark.parametrize("name", MAPS)
def test_astar_is_optimal_on_every_movingai_record(test_data: pathlib.Path, name: str) -> None:
    check_map(test_data, name, every=1)


def test_corner_cutting_is_forbidden() -> None:
    # two blocked cells touching at a corner: the diagonal between them is not allowed
    passable = np.ones((3, 3), dtype=bool)
    passable[0, 1] = passable[1, 0] = False
    length, _, _ = GridAStar(0.0).search(movingai_cost_grid(passable), (0, 0), (1, 1))
    assert length == -1.0


def test_costmap_planner_on_map2() -> None:
    world = load_map("map2")
    cm = Costmap.from_world(world)
    planner = AStarPlanner()
    res = planner.plan(cm, (-2.0, -2.0), (2.0, 2.0))
    assert res.ok and res.path is not None
    pts = res.path.points
    assert tuple(pts[0]) == (-2.0, -2.0) and tuple(pts[-1]) == (2.0, 2.0)
    # it keeps away from the cylinders and the walls: every point is outside the inscribed zone
    assert cm.cost_at(pts).max() < 253
    assert math.hypot(4, 4) <= res.path.length_m < math.hypot(4, 4) * 1.25
    # with the cost term the path keeps more clearance than the plain shortest path
    plain = AStarPlanner(cost_multiplier=0.0, smooth=False).plan(cm, (-2.0, -2.0), (2.0, 2.0))
    assert plain.path is not None
    dense = np.linspace(pts[:-1], pts[1:], 20).reshape(-1, 2)
    assert cm.cost_at(dense).astype(float).mean() <= cm.cost_at(plain.path.points).astype(float).mean() + 1e-9


def test_planning_errors_say_what_and_where() -> None:
    cm = Costmap.from_world(load_map("map2"))
    planner = AStarPlanner()
    with pytest.raises(PlanningError, match="start .* off the map"):
        planner.plan(cm, (9.0, 0.0), (0.0, 0.0))
    with pytest.raises(PlanningError, match="start .* lethal"):
        planner.plan(cm, (1.0, 1.0), (0.0, 0.0))
    with pytest.raises(PlanningError, match="goal .* blocked"):
        planner.plan(cm, (0.0, 0.0), (0.0, 2.4))
    tol = AStarPlanner(goal_tolerance_m=0.5).plan(cm, (0.0, 0.0), (1.0, 1.0))
    assert tol.ok and tol.path is not None
    assert 0.1 < math.hypot(*(tol.path.points[-1] - (1.0, 1.0))) <= 0.55


def test_no_path_is_a_result_not_an_error() -> None:
    passable = np.ones((20, 20), dtype=bool)
    passable[:, 10] = False
    lethal = ~passable
    cm = Costmap(lethal, np.zeros_like(lethal), 0.1, (0.0, 0.0))
    res = AStarPlanner().plan(cm, (0.25, 0.25), (1.85, 0.25))
    assert not res.ok and "not connected" in res.reason


def test_unknown_cells_blocked_unless_allowed() -> None:
    lethal = np.zeros((10, 30), dtype=bool)
    unknown = np.zeros_like(lethal)
    unknown[:, 14:16] = True
    cm = Costmap(lethal, unknown, 0.1, (0.0, 0.0))
    assert not AStarPlanner().plan(cm, (0.5, 0.5), (2.5, 0.5)).ok
    assert AStarPlanner(allow_unknown=True).plan(cm, (0.5, 0.5), (2.5, 0.5)).ok


def test_a_start_in_the_inscribed_zone_plans_its_way_out_and_does_not_hug_the_wall() -> None:
    # a corridor 1.2 m wide along a wall; the robot's (estimated) centre is 0.12 m from the wall, inside the
    # inscribed zone (0.16 m): the path must lead out of it and then keep the corridor's clearance
    res = 0.05
    lethal = np.zeros((24, 200), dtype=bool)
    lethal[:2] = lethal[-2:] = True  # walls at y < 0.1 and y >= 1.1
    cm = Costmap(lethal, np.zeros_like(lethal), res, (0.0, 0.0), CostmapConfig(inscribed_radius_m=0.16))
    start, goal = (0.5, 0.1 + 0.12), (9.0, 0.6)
    assert cm.cost_at(np.array([start]))[0] >= INSCRIBED
    plan = AStarPlanner().plan(cm, start, goal)
    assert plan.ok and plan.path is not None
    pts = plan.path.points
    inside = cm.cost_at(densify(pts, 0.02)) >= INSCRIBED
    # once out of the inscribed zone the path never returns into it, and it leaves within the zone's width
    first_out = int(np.argmin(inside))
    assert first_out > 0 and not inside[first_out:].any()
    assert np.hypot(*(densify(pts, 0.02)[first_out] - start)) < 0.2
    # beyond the escape it keeps clear of the inscribed edge (y 0.26) on its way to the goal (y 0.6)
    far = densify(pts, 0.05)
    assert np.all(far[far[:, 0] > 1.5][:, 1] > 0.3)


def test_the_blocked_path_check_is_its_numpy_reference() -> None:
    """Random polylines over map3's costmap with obstacles marked, from random poses, with lookaheads short and
    past the path's end (and the robot nearest its last point): the same verdict every time."""
    from hybridnav.planning.astar import path_ahead_blocked
    from hybridnav.planning.reference import path_ahead_blocked_reference
    from hybridnav.types import Pose2D
    from hybridnav.world.registry import load_map

    rng = np.random.default_rng(4)
    cm = Costmap.from_world(load_map("map3")).with_marks(rng.uniform(-2.0, 2.0, (8, 2)), 0.1)
    seen = set()
    for _ in range(400):
        path = np.cumsum(rng.normal(0.0, 0.3, (int(rng.integers(2, 12)), 2)), axis=0) + rng.uniform(-2, 2, 2)
        pose = Pose2D(*(path[-1] if rng.random() < 0.1 else rng.uniform(-2.5, 2.5, 2)), 0.0)
        look = float(rng.choice([0.2, 1.0, 5.0]))
        want = path_ahead_blocked_reference(path, pose, cm, look)
        got = path_ahead_blocked(path, pose.x, pose.y, look, cm.cost, cm.origin[0], cm.origin[1], cm.resolution)
        assert got == want
        seen.add(want)
    assert seen == {True, False}
