"""The learned end-to-end navigator: a deployable numpy policy driving from [Target, scan] (paper Eq. 3).

It ignores the pose and the map: its whole input is the target's image column and the LiDAR ranges, so it runs
unchanged on a robot (the ROS node) and in any simulator.
"""

from __future__ import annotations

import importlib.resources
import pathlib

import numpy as np

from hybridnav.learning.policy import NumpyPolicy, PolicyError
from hybridnav.types import NavObservation, Twist
from hybridnav.world.maps import WorldMap

#: the policies shipped with the package: ``hybridnav/learning/policies/<map>_<method>.npz``
SHIPPED_POLICY_MAPS = ("map1", "map2", "map3")
SHIPPED_POLICY_METHODS = ("sac", "sac_bc", "bc")


def shipped_policy_path(map_name: str, method: str = "sac_bc") -> pathlib.Path:
    """Path of the pretrained ``method`` policy for a built-in map (README there: how each was trained)."""
    if map_name not in SHIPPED_POLICY_MAPS or method not in SHIPPED_POLICY_METHODS:
        raise PolicyError(
            f"no pretrained {method} policy for map {map_name!r} (there are {', '.join(SHIPPED_POLICY_METHODS)} "
            f"for {', '.join(SHIPPED_POLICY_MAPS)}); train one with `hybridnav train --map ...` and pass --policy FILE"
        )
    return pathlib.Path(str(importlib.resources.files("hybridnav.learning") / "policies" / f"{map_name}_{method}.npz"))


def load_policy(path_or_map: str | pathlib.Path, method: str = "sac_bc") -> NumpyPolicy:
    """A policy file, or the shipped ``method`` policy when given a map name."""
    p = pathlib.Path(path_or_map)
    if isinstance(path_or_map, str) and not p.exists() and not p.suffix and "/" not in path_or_map:
        return NumpyPolicy.load(shipped_policy_path(path_or_map, method))  # a map name
    return NumpyPolicy.load(p)


class PolicyNavigator:
    """Runs a :class:`NumpyPolicy`; the scan is resampled to the policy's beam count if it differs.

    Range handling matches the simulator's observation: ``inf`` / beyond max range -> 1.0 (no return); ``NaN``
    (a broken reading) is taken as the minimum range, i.e. as an obstacle, which is the safe reading.
    """

    def __init__(
        self,
        policy: NumpyPolicy,
        max_v_mps: float,
        min_v_mps: float,
        max_w_radps: float,
        max_range_m: float,
        target_absent_value: float = 2.0,
        slope: float = 1.0,
    ) -> None:
        if not 0.0 < slope <= 1.0:
            raise PolicyError(f"tanh slope must be in (0, 1], got {slope}")
        if not max_range_m > 0:
            raise PolicyError(f"max_range_m must be > 0, got {max_range_m}")
        self.policy = policy
        self.v_lim = (min_v_mps, max_v_mps)
        self.w_max = max_w_radps
        self.max_range_m = max_range_m
        self.absent = target_absent_value
        self.slope = slope
        self.beams = policy.obs_dim - 1
        self.mode = "policy"

    def reset(self, goal: tuple[float, float], world: WorldMap, rng: np.random.Generator) -> None:
        """Nothing to plan: the policy needs no goal coordinates and no map."""
        self.mode = "policy"

    def observation(self, obs: NavObservation) -> np.ndarray:
        """The Eq. 3 vector ``[Target, r_1/r_max, ..., r_k/r_max]`` for this step."""
        r = np.asarray(obs.scan.ranges, dtype=np.float64)
        if r.size == 0:
            raise PolicyError("empty LiDAR scan")
        r = np.where(np.isnan(r), obs.scan.range_min, r)
        r = np.where(r < self.max_range_m, r, self.max_range_m) / self.max_range_m
        if r.size != self.beams:
            # nearest-beam resampling over the scan's own angles (both scans cover 360 degrees from angle 0)
            idx = np.floor(np.arange(self.beams) * r.size / self.beams).astype(np.int64)
            r = r[idx]
        t = self.absent if obs.target_column is None else float(np.clip(obs.target_column, -1.0, 1.0))
        return np.concatenate([[t], r]).astype(np.float64)

    def act(self, obs: NavObservation) -> Twist:
        a = self.policy.act(self.observation(obs), self.slope)
        lo, hi = self.v_lim
        return Twist(float(lo + (a[0] + 1.0) * 0.5 * (hi - lo)), float(a[1]) * self.w_max)
