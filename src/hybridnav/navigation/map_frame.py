"""A navigator on a built map: its map-based halves see the measured poses in the built map's frame
(:class:`hybridnav.world.built.BuiltMap`) and are aimed at the marked target in that frame."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.types import NavObservation, Pose2D, Twist
from hybridnav.world.built import BuiltMap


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
