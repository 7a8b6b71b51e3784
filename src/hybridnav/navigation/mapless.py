"""Navigation without a prior map: the classical navigator on a blank map of the area it may drive in.

The costmap starts free everywhere (unknown space is free for the global planner, as move_base's default with
``track_unknown_space: false``); the LiDAR marks and clears its obstacle layer as the robot drives, A* replans on it
(every ``replan_period_s`` and whenever the path ahead is blocked) and the DWA follows. The frame is the odometry's:
the robot starts where its odometry starts, and the goal is given in that frame.
"""

from __future__ import annotations

import math

from hybridnav.config import ConfigError
from hybridnav.world.maps import WorldMap

#: free space kept around the start and the goal (m)
DEFAULT_MARGIN_M = 5.0


def blank_world(bounds: tuple[float, float, float, float], name: str = "mapless") -> WorldMap:
    """A map with no obstacles over ``bounds`` [xmin, ymin, xmax, ymax] (m, odom frame)."""
    return WorldMap(name=name, bounds=bounds, description="no prior map: obstacles come from the LiDAR alone")


def mapless_window(
    start: tuple[float, float], goal: tuple[float, float], margin_m: float = DEFAULT_MARGIN_M
) -> tuple[float, float, float, float]:
    """The area (m, odom frame) a mapless navigator plans over: the box of ``start`` and ``goal`` grown by
    ``margin_m`` on every side."""
    vals = (*start, *goal, margin_m)
    if not all(math.isfinite(v) for v in vals) or margin_m <= 0:
        raise ConfigError(f"a mapless window needs a finite start, goal and margin > 0: {start}, {goal}, {margin_m}")
    (sx, sy), (gx, gy) = start, goal
    return (min(sx, gx) - margin_m, min(sy, gy) - margin_m, max(sx, gx) + margin_m, max(sy, gy) + margin_m)
