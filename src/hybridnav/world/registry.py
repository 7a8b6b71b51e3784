"""The map registry: built-in maps by name, and files by path."""

from __future__ import annotations

import functools
import pathlib
from typing import Any

from hybridnav.config import read_yaml, unknown_name_message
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


def load_map(name_or_path: str) -> WorldMap:
    """A built-in map by name, or a map file by path.

    A path may be a YAML world (primitives), a ROS map_server YAML (it has an ``image`` key), a Moving AI
    ``.map`` file (1 m cells) or a Gazebo world (``.world`` / ``.sdf``, :mod:`hybridnav.world.sdf`). An unknown
    name lists the built-in ones and the closest matches. Maps are cached, keyed on the files' modification times
    and sizes: a file edited since it was loaded is read again.
    """
    if name_or_path in BUILTIN_MAPS:
        return _load_cached(name_or_path, ())
    return _load_cached(name_or_path, _stamps(name_or_path))


def _stamps(name_or_path: str) -> tuple[tuple[str, int, int], ...]:
    """(path, mtime_ns, size) of a map file and of the files it refers to (a ROS map's image, a world's grid)."""
    path = pathlib.Path(name_or_path)
    files = [path]
    if path.suffix in (".yaml", ".yml") and path.is_file():
        try:
            head = read_yaml(path, "map file", MapError)
        except MapError:
            head = None
        if isinstance(head, dict):
            grid: dict[str, Any] = head["grid"] if isinstance(head.get("grid"), dict) else {}
            for ref in (head.get("image"), grid.get("ros_map"), grid.get("movingai")):
                if isinstance(ref, str):
                    files.append(path.parent / ref)
    out = []
    for f in files:
        try:
            st = f.stat()
            out.append((str(f), st.st_mtime_ns, st.st_size))
        except OSError:
            out.append((str(f), -1, -1))
    return tuple(out)


@functools.lru_cache(maxsize=32)
def _load_cached(name_or_path: str, stamps: tuple[tuple[str, int, int], ...]) -> WorldMap:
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
        head = read_yaml(path, "map file", MapError)
        if isinstance(head, dict) and "image" in head:
            return grid_world(load_ros_map(path), name=path.stem)
        return load_world_yaml(path)
    if path.suffix in (".world", ".sdf"):
        from hybridnav.world.sdf import load_sdf_world

        return load_sdf_world(path)
    raise MapError(
        f"{path}: unknown map file type {path.suffix!r}; use .yaml (world or ROS map), .map (Moving AI) or .world / "
        ".sdf (Gazebo)"
    )
