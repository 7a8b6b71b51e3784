"""The map the map-based halves of a navigator use: the simulator's own (``truth``) or one the robot built by
exploring the world with SLAM (``built``), as on the paper's real robot (its Fig. 19(a)).

With ``built`` the costmap, A* and AMCL work on the map ``hybridnav explore`` wrote for that world, robot and
seed (built once and cached under :func:`cache_home`, or read from a folder the user names); the simulator still
runs the true world. The built map's frame is where SLAM started, and the one transform between it and the world
is the exploration's start pose, which the person who put the robot down knows: the navigator's measured poses and
the target as marked (the true target plus the marking error) go through it, so SLAM's drift reaches the navigator
as it would on a robot. Nothing fits the built map to the true one.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import sys
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.geometry import between
from hybridnav.types import NavObservation, Pose2D, Twist


def cache_home() -> pathlib.Path:
    """Where built maps are cached: ``$HYBRIDNAV_CACHE_DIR``, else ``$XDG_CACHE_HOME/hybridnav``, else
    ``~/.cache/hybridnav``."""
    if os.environ.get("HYBRIDNAV_CACHE_DIR"):
        return pathlib.Path(os.environ["HYBRIDNAV_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "hybridnav"


def built_map_dir(map_name: str, robot: str | None, seed: int, quiet: bool = False) -> pathlib.Path:
    """The folder of the map ``hybridnav explore`` builds of ``map_name`` with ``robot`` from the episode of
    ``seed`` (its start); explored now when the cache does not hold it yet (a progress line on stderr)."""
    from hybridnav.eval.explore import explore, print_explore_progress, write_explore

    key = f"{pathlib.Path(map_name).stem if map_name.endswith(('.yaml', '.yml')) else map_name}-{robot or 'default'}"
    out = cache_home() / "built_maps" / f"{key}-seed{seed}"
    if (out / "explore.json").is_file() and (out / "map.yaml").is_file():
        return _home_relative(out)
    if not quiet:
        print(f"hybridnav: exploring {map_name} to build its map (once; cached in {out})", file=sys.stderr)
    res = explore(map_name, robot, seed, progress=None if quiet else print_explore_progress)
    write_explore(res, out, session=False)
    if not quiet:
        print(f"\nhybridnav: {res.record['ended']}; {100 * res.record['mapped_share']:.1f} % mapped", file=sys.stderr)
    return _home_relative(out)


def _home_relative(path: pathlib.Path) -> pathlib.Path:
    """``path`` with the user's home folder written ``~`` (results then name no machine's paths)."""
    home = pathlib.Path.home()
    return pathlib.Path("~") / path.relative_to(home) if path.is_relative_to(home) else path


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


class MapFrameNavigator:
    """A navigator whose map-based halves work on a built map: it sees the measured poses in the built map's
    frame and is aimed at the marked target in that frame; everything else passes through unchanged (the scan,
    the camera, the velocity are in the robot's frame). Other attributes are the wrapped navigator's."""

    def __init__(self, inner: Any, built: BuiltMap) -> None:
        self.inner = inner
        self.built = built

    @property
    def mode(self) -> str:
        return str(self.inner.mode)

    def reset(self, goal: tuple[float, float], world: Any = None, rng: np.random.Generator | None = None) -> None:
        """``goal``: the target as marked, in the world frame (m); ``world`` (the simulator's) is not used."""
        gx, gy, _ = self.built.to_map(float(goal[0]), float(goal[1]))
        try:
            self.inner.reset((gx, gy), self.built.world, rng)
        except ConfigError:
            # a mark on a wall of the built map: the person marks the free floor next to it instead
            from hybridnav.planning.costmap import free_goal_near

            near = free_goal_near(self.built.world, (gx, gy))
            if near is None:
                raise
            self.inner.reset(near, self.built.world, rng)

    def act(self, obs: NavObservation) -> Twist:
        p = obs.pose
        x, y, th = self.built.to_map(p.x, p.y, p.theta)
        return self.inner.act(replace(obs, pose=Pose2D(x, y, th)))  # type: ignore[no-any-return]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)
