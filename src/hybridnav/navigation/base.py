"""The navigator interface every method implements, so ``evaluate`` and the ROS node can run any of them."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from hybridnav.types import NavObservation, Twist
from hybridnav.world.maps import WorldMap


class Navigator(Protocol):
    """Drives a robot to a goal: ``reset`` once per episode, then ``act`` every control step."""

    #: the navigator's current mode, for logs and plots (e.g. "navigate", "recovery:rotate")
    mode: str

    def reset(self, goal: tuple[float, float], world: WorldMap, rng: np.random.Generator) -> None:
        """A new episode towards ``goal`` (x, y in the map frame, m) on ``world``."""
        ...

    def act(self, obs: NavObservation) -> Twist:
        """The velocity command (robot frame) for this step; always finite and within the robot's limits."""
        ...
