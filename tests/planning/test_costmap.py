"""Costmap layers against brute-force references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav.planning.costmap import INSCRIBED, LETHAL, NO_INFORMATION, Costmap, CostmapConfig, squared_edt
from hybridnav.types import LaserScan, Pose2D
from hybridnav.world.registry import load_map


def brute_costs(lethal: np.ndarray, res: float, cfg: CostmapConfig) -> np.ndarray:
    js, is_ = np.nonzero(lethal)
    h, w = lethal.shape
    out = np.zeros((h, w), dtype=np.int64)
    for j in range(h):
        for i in range(w):
            d = math.sqrt(np.min((js - j) ** 2 + (is_ - i) ** 2)) * res if len(js) else math.inf
            if d == 0:
                out[j, i] = LETHAL
            elif d <= cfg.inscribed_radius_m:
                out[j, i] = INSCRIBED
            elif d <= cfg.inflation_radius_m:
                out[j, i] = math.floor(252 * math.exp(-cfg.cost_scaling_factor * (d - cfg.inscribed_radius_m)))
    return out


@pytest.mark.parametrize("seed", range(3))
def test_inflation_matches_the_ros_formula_by_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lethal = rng.random((30, 40)) < 0.02
    cfg = CostmapConfig(resolution_m=0.05, inflation_radius_m=0.6, cost_scaling_factor=3.0)
    cm = Costmap(lethal, np.zeros_like(lethal), 0.05, (0.0, 0.0), cfg)
    np.testing.assert_array_equal(cm.cost.astype(np.int64), brute_costs(lethal, 0.05, cfg))


def test_squared_edt_exact() -> None:
    rng = np.random.default_rng(5)
    mask = rng.random((17, 23)) < 0.05
    js, is_ = np.nonzero(mask)
    ref = np.array([[np.min((js - j) ** 2 + (is_ - i) ** 2) for i in range(23)] for j in range(17)])
    np.testing.assert_array_equal(squared_edt(mask), ref)


def test_unknown_cells_keep_no_information() -> None:
    lethal = np.zeros((10, 10), dtype=bool)
    unknown = np.zeros_like(lethal)
    unknown[0, :] = True
    cm = Costmap(lethal, unknown, 0.1, (0.0, 0.0))
    assert np.all(cm.cost[0] == NO_INFORMATION) and np.all(cm.cost[1:] == 0)


def test_rasterized_map1_walls_and_interior() -> None:
    cm = Costmap.from_world(load_map("map1"))
    assert cm.shape == (100, 100)
    assert cm.cost_at(np.array([[0.0, 2.42], [2.42, 0.0], [-2.45, -1.0]])).tolist() == [LETHAL] * 3
    assert cm.cost_at(np.array([[0.0, 0.0]]))[0] == 0
    # the first lethal row has its centre at y = 2.375 (cells whose centre is within half a cell of the wall);
    # inflation reaches 1 m from there: cell centre 1.425 is inflated, 1.325 is not
    assert cm.cost_at(np.array([[0.0, 1.40]]))[0] == math.floor(252 * math.exp(-3.0 * (0.95 - 0.105)))
    assert cm.cost_at(np.array([[0.0, 1.30]]))[0] == 0


def test_obstacle_layer_marks_and_clears() -> None:
    cm = Costmap.from_world(load_map("map1"))
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = np.full(360, np.inf)
    ranges[180] = 1.0  # a return straight ahead at 1 m: something the map does not know
    pose = Pose2D(-1.0, 0.0, 0.0)
    assert cm.update_from_scan(pose, LaserScan(ranges, angles, 0.12, 3.5))
    assert cm.cost_at(np.array([[0.0, 0.0]]))[0] == LETHAL
    assert cm.cost_at(np.array([[-0.07, 0.0]]))[0] == INSCRIBED  # cell centre 0.1 m from the hit cell centre
    # the thing moved away: the next scan's ray passes through the cell and clears it
    ranges[180] = np.inf
    assert cm.update_from_scan(pose, LaserScan(ranges, angles, 0.12, 3.5))
    assert cm.cost_at(np.array([[0.0, 0.0]]))[0] == 0
    # static walls are never cleared
    assert cm.cost_at(np.array([[2.42, 0.0]]))[0] == LETHAL
    # a hit near the goal being driven to is not marked
    ranges[180] = 1.0
    cm.update_from_scan(pose, LaserScan(ranges, angles, 0.12, 3.5), ignore_xy=(0.05, 0.0), ignore_radius_m=0.3)
    assert cm.cost_at(np.array([[0.0, 0.0]]))[0] == 0


def test_windowed_reinflation_equals_full_recompute() -> None:
    cm = Costmap.from_world(load_map("map2"))
    rng = np.random.default_rng(1)
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    for _ in range(5):
        ranges = rng.uniform(0.3, 3.0, 90)
        cm.update_from_scan(Pose2D(*rng.uniform(-1.5, 1.5, 2), 0.0), LaserScan(ranges, angles, 0.12, 3.5))
    windowed = cm.cost.copy()
    cm.reinflate()
    np.testing.assert_array_equal(windowed, cm.cost)


def test_only_what_changed_is_reinflated_and_the_result_is_the_full_recompute() -> None:
    """A scan that sees what the layer already holds changes nothing (its hits are cleared and marked again); a
    robot driving past obstacles, scan by scan, gets the costs of a full re-inflation at every step."""
    cm = Costmap.from_world(load_map("map3"))
    rng = np.random.default_rng(2)
    angles = np.linspace(-math.pi, math.pi, 180, endpoint=False)
    scan = LaserScan(rng.uniform(0.3, 3.0, 180), angles, 0.12, 3.5)
    assert cm.update_from_scan(Pose2D(-1.0, 0.0, 0.0), scan)
    layer, cost = cm.obstacle.copy(), cm.cost.copy()
    assert not cm.update_from_scan(Pose2D(-1.0, 0.0, 0.0), scan)  # the same scan again: nothing new
    np.testing.assert_array_equal(layer, cm.obstacle)
    np.testing.assert_array_equal(cost, cm.cost)
    posts = rng.uniform(0.4, 2.5, 180)
    for k in range(30):
        x = -1.5 + 0.1 * k
        ranges = posts + rng.normal(0.0, 0.02, 180)  # the same things, seen again a little differently
        ranges[rng.integers(0, 180, 10)] = np.inf
        cm.update_from_scan(Pose2D(x, 0.2 * math.sin(k), 0.05 * k), LaserScan(ranges, angles, 0.12, 3.5))
        windowed = cm.cost.copy()
        cm.reinflate()
        np.testing.assert_array_equal(windowed, cm.cost, err_msg=f"scan {k}")


def test_trajectory_cost_is_the_max_along_it() -> None:
    cm = Costmap.from_world(load_map("map2"))
    traj = np.array([[[0.0, 0.0], [0.5, 0.5], [0.9, 0.9]], [[0.0, 0.0], [-0.2, 0.0], [-0.4, 0.0]]])
    c = cm.trajectory_cost(traj)
    assert c[0] == LETHAL  # ends inside the cylinder at (1, 1) (within its radius)
    assert c[1] == cm.cost_at(traj[1]).max()


def test_from_world_at_resamples_a_grid_of_another_resolution_keeping_its_extent_and_thin_walls() -> None:
    from hybridnav.world.maps import OccupancyGrid, grid_world

    data = np.zeros((100, 150), np.int8)  # 4.5 m x 3.0 m at 0.03 m
    data[:, 70] = 100  # a wall one cell (3 cm) thick at x = 2.1 m
    data[80:, :20] = -1  # an unknown corner
    world = grid_world(OccupancyGrid(data, 0.03, (-1.0, 2.0, 0.0)), "fine grid")
    native = Costmap.from_world(world, CostmapConfig(resolution_m=0.05))
    assert native.resolution == pytest.approx(0.03)  # from_world keeps the grid as is
    cm = Costmap.from_world_at(world, CostmapConfig(resolution_m=0.05, inflation_radius_m=0.0, inscribed_radius_m=0.0))
    assert cm.resolution == pytest.approx(0.05) and cm.origin == pytest.approx((-1.0, 2.0))
    assert cm.static_lethal.shape == (60, 90)  # 3.0 m x 4.5 m at 0.05 m
    cols = np.nonzero(cm.static_lethal.any(axis=0))[0]
    assert cols.tolist() == [int((70 + 0.5) * 0.03 / 0.05)]  # the wall where it was, in metres
    assert cm.static_lethal[:, cols[0]].all()  # and unbroken
    assert cm.unknown[-1, 0] and not cm.unknown[0, 0] and not cm.unknown[-1, -1]
    same = Costmap.from_world_at(world, CostmapConfig(resolution_m=0.03))
    assert same.static_lethal.shape == data.shape
