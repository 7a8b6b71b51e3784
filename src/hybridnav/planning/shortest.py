"""Shortest collision-free path lengths on a map, for SPL and for episode time limits."""

from __future__ import annotations

import math

import numpy as np

from hybridnav.planning.astar import AStarPlanner
from hybridnav.planning.costmap import Costmap, CostmapConfig, PlanningError
from hybridnav.world.maps import WorldMap


class ShortestPaths:
    """Shortest paths on the static ``world`` for a disc robot of ``robot_radius_m`` (its costmap built once)."""

    def __init__(self, world: WorldMap, robot_radius_m: float) -> None:
        self.world = world
        self.costmap = Costmap.from_world(
            world, CostmapConfig(inflation_radius_m=0.0, inscribed_radius_m=robot_radius_m)
        )
        self._planner = AStarPlanner(cost_multiplier=0.0, goal_tolerance_m=0.5)

    def to_reach(self, start: np.ndarray, goal: np.ndarray, reach_m: float) -> float:
        """Length (m) of the shortest collision-free path from ``start`` (x, y, ...) to within ``reach_m`` of
        ``goal`` (x, y) in the map frame; the straight line when the start is off the costmap, NaN when no path
        exists."""
        try:
            res = self._planner.plan(self.costmap, (start[0], start[1]), (goal[0], goal[1]))
        except PlanningError:
            return float(math.hypot(goal[0] - start[0], goal[1] - start[1])) - reach_m
        if res.path is None:
            return float("nan")
        return max(0.0, res.path.length_m - reach_m)
