"""A match's spread (slam/ridge.py) and the constraints with principal axes it gives the loop closures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from extras_skip import require_extra
from hybridnav.slam import ridge
from hybridnav.slam.config import SlamConfig
from hybridnav.slam.graph import Constraint, PoseGraph
from hybridnav.slam.scan import Field


def _wall(x0: float, y0: float, x1: float, y1: float, step: float = 0.02) -> np.ndarray:
    n = max(2, int(math.hypot(x1 - x0, y1 - y0) / step))
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n)])


def _spread(world: np.ndarray, scan: np.ndarray, pose: np.ndarray) -> tuple[tuple[float, float, float], bool]:
    fld = Field.of(world, 0.05, 0.05)
    grid = ridge.response_grid(scan, fld.values, fld.ox, fld.oy, fld.res, pose, 10)
    cov, inside = ridge.match_spread(grid, fld.res, 0.05)
    return ridge.principal_sigmas(cov, 0.05, float(pose[2])), inside


def test_response_grid_is_the_mean_field_value_at_each_shift() -> None:
    world = _wall(-2, 1, 2, 1)
    fld = Field.of(world, 0.05, 0.05)
    scan = _wall(-1, 1, 1, 1)[::5]
    pose = np.array([0.0, 0.0, 0.0])
    grid = ridge.response_grid(scan, fld.values, fld.ox, fld.oy, fld.res, pose, 3)
    ci = np.floor((scan[:, 1] - fld.oy) / fld.res).astype(int)
    cj = np.floor((scan[:, 0] - fld.ox) / fld.res).astype(int)
    for di in (-3, 0, 2):
        for dj in (-1, 0, 3):
            want = np.mean([fld.values[i + di, j + dj] for i, j in zip(ci, cj, strict=True)])
            assert grid[di + 3, dj + 3] == pytest.approx(float(want), rel=1e-5)
    assert grid[3].max() > grid[0].max()  # on the wall beats a row off it


def test_a_corridor_leaves_its_length_open_and_a_corner_pins_both_axes() -> None:
    # a corridor along a line at 30 degrees: two long parallel walls, seen from inside
    yaw = math.radians(30)
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    corridor = np.vstack([_wall(-6, -0.8, 6, -0.8), _wall(-6, 0.8, 6, 0.8)]) @ rot.T
    scan = np.vstack([_wall(-2, -0.8, 2, -0.8), _wall(-2, 0.8, 2, 0.8)])[::3]  # the robot's frame is the corridor's
    (s_big, s_small, axis), inside = _spread(corridor, scan, np.array([0.0, 0.0, yaw]))
    assert not inside  # the ridge runs off the +-0.5 m grid
    assert s_big > 3 * s_small
    assert s_small < 0.08
    assert abs(axis) < math.radians(5)  # along the robot's x: the corridor
    # a room's corner: walls on two sides
    corner = np.vstack([_wall(0, 0, 4, 0), _wall(0, 0, 0, 4)])
    scan = np.vstack([_wall(-1, -1, 2, -1), _wall(-1, -1, -1, 2)])[::3]
    (s_big, s_small, _), inside = _spread(corner, scan, np.array([1.0, 1.0, 0.0]))
    assert inside
    assert s_big < 0.08 and s_small < 0.08


def test_principal_sigmas_turn_into_the_frame_asked_for() -> None:
    cov = np.array([[0.04, 0.0], [0.0, 0.0001]])  # long along the map's x
    s_big, s_small, axis = ridge.principal_sigmas(cov, 0.0, math.pi / 2)
    assert s_big == pytest.approx(0.2) and s_small == pytest.approx(0.01)
    assert abs(abs(axis) - math.pi / 2) < 1e-9  # the map's x is the frame's -y: an axis at +-90 degrees


def test_a_constraint_with_axes_whitens_as_gtsam_does() -> None:
    require_extra("slam", "gtsam")
    import gtsam

    c = Constraint("loop", 0, 1, (1.0, 0.5, 0.3), (2.0, 0.05, 0.02), 0.0, 0.7)
    g = PoseGraph()
    factor = g._factor(c)
    values = gtsam.Values()
    values.insert(0, gtsam.Pose2(0.0, 0.0, 0.0))
    values.insert(1, gtsam.Pose2(1.0, 0.5, 0.3) * gtsam.Pose2(0.01, -0.02, 0.005))
    e = gtsam.Pose2.Logmap(gtsam.Pose2(1.0, 0.5, 0.3).between(values.atPose2(1)))
    assert math.sqrt(2 * factor.error(values)) == pytest.approx(c.whitened(np.asarray(e)), rel=1e-6)
    again = Constraint.from_json(c.to_json())
    assert again == c


def test_a_loop_that_knows_only_across_moves_the_graph_only_across() -> None:
    """Three keyframes in a line by odometry; a loop says the last is 0.3 m further along x and 0.1 m off in y.
    With the loop's x open (a corridor along x) the solution takes the y and leaves the x to the odometry."""
    require_extra("slam", "gtsam")
    odo = (1.0, 0.0, 0.0)

    def solve(loop_sigmas: tuple[float, float, float]) -> np.ndarray:
        g = PoseGraph()
        for k in range(3):
            g.add_node(np.array([float(k), 0.0, 0.0]))
        g.add(Constraint("prior", 0, 0, (0.0, 0.0, 0.0), (1e-3, 1e-3, 1e-3)))
        g.add(Constraint("match", 0, 1, odo, (0.05, 0.05, 0.01)))
        g.add(Constraint("match", 1, 2, odo, (0.05, 0.05, 0.01)))
        g.add(Constraint("loop", 0, 2, (2.3, 0.1, 0.0), loop_sigmas, 0.0))
        return g.optimize(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]))

    iso = solve((0.05, 0.05, 0.02))
    ridge_loop = solve((4.0, 0.05, 0.02))
    assert iso[2, 0] > 2.1  # the isotropic loop drags the last keyframe along x
    assert abs(ridge_loop[2, 0] - 2.0) < 0.01  # the ridge's loop does not
    assert ridge_loop[2, 1] > 0.04  # but it still pulls across
    assert SlamConfig().loop_ridge_ratio > 1
