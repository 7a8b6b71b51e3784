"""The pretrained policies shipped in ``hybridnav/policy/pretrained/<map>_<method>.npz`` and how a method finds
its policy.

Rule (:func:`resolve_policy`): an explicit ``--policy`` (a file, or the name of a paper map for its shipped
policy) wins; otherwise the shipped policy of the map being driven; on any other map (a user's own map, the
real ROS maps) the shipped policy of :data:`DEFAULT_POLICY_MAP`, map3: it was trained among moving obstacles,
and its input (the target column and 24 LiDAR ranges, no map) does not depend on the map it was trained on.

Those are the TurtleBot3 Burger's. Other robot profiles have their own, ``pretrained/<robot>_<map>_<method>.npz``
(:data:`ROBOT_POLICIES`), found by the same rule.
"""

from __future__ import annotations

import importlib.resources
import pathlib

from hybridnav.policy.numpy_policy import NumpyPolicy, PolicyError

#: the maps and methods with a shipped policy
SHIPPED_POLICY_MAPS = ("map1", "map2", "map3")
SHIPPED_POLICY_METHODS = ("sac", "sac_bc", "bc", "dagger", "dagger_robust")
#: the best shipped policy of each map, by its deterministic success on seeds 0-199 (README): what ``learned``
#: names
BEST_LEARNED = {"map1": "dagger", "map2": "dagger", "map3": "dagger"}
#: whose shipped policy drives on a map without one of its own
DEFAULT_POLICY_MAP = "map3"
#: the robot the policies above were trained for (the default profile)
DEFAULT_ROBOT = "turtlebot3_burger"
#: the shipped policies of other robot profiles: robot -> (maps, methods); ``learned`` is their dagger
ROBOT_POLICIES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {"limo": (("map2", "map3"), ("dagger",))}


def shipped_policy_path(map_name: str, method: str = "sac_bc", robot: str | None = None) -> pathlib.Path:
    """Path of the pretrained ``method`` policy for a paper map (README there: how each was trained) and robot
    profile (None: the TurtleBot3 Burger); ``learned`` is the map's best (:data:`BEST_LEARNED`)."""
    if robot not in (None, DEFAULT_ROBOT):
        maps, methods = ROBOT_POLICIES.get(str(robot), ((), ()))
        if method == "learned":
            method = "dagger"
        if map_name not in maps or method not in methods:
            have = f"there are {', '.join(methods)} for {', '.join(maps)}" if maps else "there are none"
            raise PolicyError(
                f"no pretrained {method} policy for robot {robot!r} on map {map_name!r} ({have}); train one with "
                f"`hybridnav train --robot {robot} --map ...` and pass --policy FILE"
            )
        return pathlib.Path(
            str(importlib.resources.files("hybridnav.policy") / "pretrained" / f"{robot}_{map_name}_{method}.npz")
        )
    if method == "learned" and map_name in BEST_LEARNED:
        method = BEST_LEARNED[map_name]
    if map_name not in SHIPPED_POLICY_MAPS or method not in SHIPPED_POLICY_METHODS:
        raise PolicyError(
            f"no pretrained {method} policy for map {map_name!r} (there are {', '.join(SHIPPED_POLICY_METHODS)} "
            f"for {', '.join(SHIPPED_POLICY_MAPS)}); train one with `hybridnav train --map ...` and pass --policy FILE"
        )
    return pathlib.Path(str(importlib.resources.files("hybridnav.policy") / "pretrained" / f"{map_name}_{method}.npz"))


#: the shipped BARN policy (the Jackal's, :mod:`hybridnav.experiments.barn.learned`)
BARN_POLICY = "jackal_barn_dagger.npz"


def barn_policy_path() -> pathlib.Path:
    """Path of the shipped BARN policy (README there: how it was trained)."""
    return pathlib.Path(str(importlib.resources.files("hybridnav.policy") / "pretrained" / BARN_POLICY))


def _is_map_name(text: str) -> bool:
    p = pathlib.Path(text)
    return not p.exists() and not p.suffix and "/" not in text


def load_policy(path_or_map: str | pathlib.Path, method: str = "sac_bc", robot: str | None = None) -> NumpyPolicy:
    """A policy file, or the shipped ``method`` policy for ``robot`` when given the name of a paper map."""
    if isinstance(path_or_map, str) and _is_map_name(path_or_map):
        return NumpyPolicy.load(shipped_policy_path(path_or_map, method, robot))
    return NumpyPolicy.load(pathlib.Path(path_or_map))


def resolve_policy(method: str, policy: str | None, map_name: str | None, robot: str | None = None) -> tuple[str, bool]:
    """What ``load_policy`` should load for ``method`` driving ``robot`` on ``map_name``: (file or map name,
    whether it is the :data:`DEFAULT_POLICY_MAP` fallback for a map without a shipped policy). See the module
    docstring."""
    if policy:
        return policy, False
    maps = SHIPPED_POLICY_MAPS if robot in (None, DEFAULT_ROBOT) else ROBOT_POLICIES.get(str(robot), ((),))[0]
    if map_name in maps:
        return str(map_name), False
    return DEFAULT_POLICY_MAP, True
