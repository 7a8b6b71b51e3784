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

import os
import pathlib
import sys

from hybridnav.conditions import Conditions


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
    from hybridnav.explore.explorer import explore
    from hybridnav.explore.outputs import print_explore_progress, write_explore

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


def with_built_map(
    conditions: Conditions, map_name: str, robot: str | None, seed: int, quiet: bool = False
) -> Conditions:
    """``conditions`` with the folder of the built map they ask for (``map_source`` built, no ``map_dir``): the
    one :func:`built_map_dir` holds, explored now when the cache does not; other conditions as they are. A run's
    spec (:class:`hybridnav.eval.spec.RunSpec`) takes the folder; building the map is this step, the caller's."""
    from dataclasses import replace

    if conditions.map_source != "built" or conditions.map_dir is not None:
        return conditions
    return replace(conditions, map_dir=str(built_map_dir(map_name, robot, seed, quiet)))
