"""The map registry: built-in maps by name, and files by path."""

from __future__ import annotations

import functools
import pathlib

import yaml

from hybridnav.config import unknown_name_message
from hybridnav.world.maps import (
    MapError,
    WorldMap,
    grid_world,
    load_movingai_map,
    load_ros_map,
    load_world_yaml,
)

DATA_DIR = pathlib.Path(__file__).resolve().parent / "data"

#: built-in map name -> YAML world file in ``world/data``
BUILTIN_MAPS: dict[str, str] = {
    "map1": "map1.yaml",
    "map2": "map2.yaml",
    "map3": "map3.yaml",
    "irsim_world": "irsim_world.yaml",
    "turtlebot3_world": "turtlebot3_world.yaml",
    "aws_small_house": "aws_small_house.yaml",
}


def available_maps() -> list[str]:
    """Names of the built-in maps."""
    return sorted(BUILTIN_MAPS)


@functools.lru_cache(maxsize=32)
def load_map(name_or_path: str) -> WorldMap:
    """A built-in map by name, or a map file by path.

    A path may be a YAML world (primitives), a ROS map_server YAML (it has an ``image`` key), or a Moving AI
    ``.map`` file (1 m cells). An unknown name lists the built-in ones and the closest matches.
    """
    if name_or_path in BUILTIN_MAPS:
        return load_world_yaml(DATA_DIR / BUILTIN_MAPS[name_or_path])
    path = pathlib.Path(name_or_path)
    if not path.exists():
        if path.suffix or "/" in name_or_path:
            raise MapError(f"map file {name_or_path!r} does not exist")
        raise MapError(unknown_name_message("map", name_or_path, BUILTIN_MAPS) + " (or give a path to a map file)")
    if path.suffix == ".map":
        return grid_world(load_movingai_map(path), name=path.stem)
    if path.suffix in (".yaml", ".yml"):
        try:
            head = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as e:
            raise MapError(f"{path}: cannot read: {e}") from e
        if isinstance(head, dict) and "image" in head:
            return grid_world(load_ros_map(path), name=path.stem)
        return load_world_yaml(path)
    raise MapError(f"{path}: unknown map file type {path.suffix!r}; use .yaml (world or ROS map) or .map (Moving AI)")
