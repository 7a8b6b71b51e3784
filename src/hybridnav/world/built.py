"""A map the robot built (``hybridnav explore``'s map.yaml and explore.json) as the navigator uses it: the world to
plan and localize on, placed in the simulator's world by the exploration's start pose.

The built map's frame is where SLAM started, and the one transform between it and the world is the exploration's
start pose, which the person who put the robot down knows: the navigator's measured poses and the target as marked
go through it, so SLAM's drift reaches the navigator as it would on a robot. Nothing fits the built map to the true
one.
"""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.geometry import between


@dataclass(frozen=True)
class BuiltMap:
    """A built map as the navigator uses it: the world to plan and localize on, and the pose (x, y, yaw; world
    frame, m and rad) of its frame's origin in the simulator's world: the exploration's start pose."""

    world: Any
    origin_in_world: tuple[float, float, float]
    folder: str

    def to_map(self, x: float, y: float, yaw: float = 0.0) -> tuple[float, float, float]:
        """A world-frame pose in the built map's frame."""
        mx, my, myaw = between(np.asarray(self.origin_in_world), np.array([x, y, yaw]))
        return (float(mx), float(my), float(myaw))


def load_built_map(folder: str | pathlib.Path) -> BuiltMap:
    """The map ``explore`` wrote in ``folder`` (map.yaml and explore.json, whose ``start_pose`` places it in the
    world); a folder without them is a ``ConfigError`` that says what to run."""
    from hybridnav.world.maps import grid_world, load_ros_map

    folder = pathlib.Path(folder).expanduser()
    meta = folder / "explore.json"
    if not (folder / "map.yaml").is_file() or not meta.is_file():
        raise ConfigError(
            f"--map-source built:{folder}: needs map.yaml and explore.json there (the start pose places the map in "
            "the world); write them with `hybridnav explore --out DIR`"
        )
    try:
        start = json.loads(meta.read_text())["start_pose"]
        pose = (float(start[0]), float(start[1]), float(start[2]))
    except (ValueError, KeyError, IndexError, TypeError) as e:
        raise ConfigError(f"{meta}: no readable start_pose [x, y, yaw] ({e}); write it again with explore") from None
    if not all(math.isfinite(v) for v in pose):
        raise ConfigError(f"{meta}: start_pose {list(pose)} is not finite")
    grid = load_ros_map(folder / "map.yaml")
    return BuiltMap(grid_world(grid, f"built:{folder.name}"), pose, str(folder))
