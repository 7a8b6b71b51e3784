"""The navigator interface every method implements, so ``evaluate`` and the ROS node can run any of them."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from hybridnav.types import NavObservation, Pose2D, Twist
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


@runtime_checkable
class StagedNavigator(Navigator, Protocol):
    """A navigator whose step splits in two (the classical navigator): :meth:`observe`, what carries state into the
    next steps whoever drives, and :meth:`decide`, the command; ``act(obs)`` is ``decide(observe(obs))``. A hybrid
    that does not use its command this step calls :meth:`stand_by` instead of :meth:`decide`."""

    def observe(self, obs: NavObservation) -> Pose2D:
        """Update the pose estimate and the maps from ``obs``; the pose estimate (map frame)."""
        ...

    def decide(self, pose: Pose2D) -> Twist:
        """The command for this step, from ``pose`` (what :meth:`observe` returned)."""
        ...

    def stand_by(self) -> None:
        """Another navigator drives this step."""
        ...
