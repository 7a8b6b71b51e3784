"""The paper's hybrid navigator (section 3.5, Fig. 11): the learned policy when the target is seen, A* + DWA on
the map (with the imperfect pose) when it is not.

Each control step the detector looks at the camera frame (or, without a frame, the observation's target column,
which the simulator computes exactly); ``seen_frames`` consecutive detections hand control to the policy and
``lost_frames`` consecutive misses hand it back, so the mode does not chatter at the edge of the field of view.
The classical navigator runs every step either way (its pose estimate, costmap and moving-obstacle tracker stay
current), and only its command is discarded while the policy drives. A detector that raises is logged once and
counted as "not seen": the robot keeps going on the map, never on a stale detection.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from hybridnav.navigation.base import Navigator
from hybridnav.navigation.policy import PolicyNavigator
from hybridnav.types import NavObservation, Twist
from hybridnav.world.maps import WorldMap

log = logging.getLogger(__name__)


class Detector(Protocol):
    """Finds the target in an RGB frame: the detections (each with ``normalized_center(width)``)."""

    def detect(self, frame: np.ndarray) -> list: ...  # type: ignore[type-arg]


@dataclass(frozen=True)
class HybridConfig:
    #: consecutive frames with the target seen before the policy takes over
    seen_frames: int = 2
    #: consecutive frames without it before the classical navigator takes over again
    lost_frames: int = 5

    def __post_init__(self) -> None:
        if self.seen_frames < 1 or self.lost_frames < 1:
            raise ValueError("hybrid: seen_frames and lost_frames must be >= 1")


class HybridNavigator:
    """Switches between a :class:`PolicyNavigator` and a map-based navigator (``mode`` says which drives)."""

    def __init__(
        self,
        policy: PolicyNavigator,
        classical: Navigator,
        detector: Detector | None = None,
        config: HybridConfig | None = None,
        limits: tuple[float, float, float] = (-0.22, 0.22, 2.5),
    ) -> None:
        self.policy = policy
        self.classical = classical
        self.detector = detector
        self.config = config or HybridConfig()
        self.limits = limits
        self.mode = "classical"
        self.using_policy = False
        self._seen = 0
        self._lost = 0
        self._detector_failed = False
        self.switches = 0

    def reset(self, goal: tuple[float, float], world: WorldMap, rng: np.random.Generator) -> None:
        """A new episode: the classical navigator plans to ``goal`` (the target's map position, m)."""
        self.classical.reset(goal, world, rng)
        self.policy.reset(goal, world, rng)
        self.using_policy = False
        self._seen = self._lost = 0
        self.switches = 0
        self.mode = "classical"

    def target_column(self, obs: NavObservation) -> float | None:
        """The target's normalized image column this step, or None."""
        if self.detector is None or obs.frame is None:
            return obs.target_column
        try:
            found = self.detector.detect(obs.frame)
        except Exception as e:  # a broken detector must not stop the robot on a stale command
            if not self._detector_failed:
                log.warning("detector failed (%s); driving on the map until it recovers", e)
                self._detector_failed = True
            return None
        if not found:
            return None
        best = max(found, key=lambda d: getattr(d, "score", 1.0))
        return float(best.normalized_center(obs.frame.shape[1]))

    def act(self, obs: NavObservation) -> Twist:
        col = self.target_column(obs)
        if col is not None:
            self._seen += 1
            self._lost = 0
        else:
            self._lost += 1
            self._seen = 0
        was = self.using_policy
        if not self.using_policy and self._seen >= self.config.seen_frames:
            self.using_policy = True
        elif self.using_policy and self._lost >= self.config.lost_frames:
            self.using_policy = False
        self.switches += int(was != self.using_policy)
        classical_cmd = self.classical.act(obs)
        if self.using_policy:
            cmd = self.policy.act(replace(obs, target_column=col))
            self.mode = self.policy.mode
        else:
            cmd = classical_cmd
            self.mode = f"classical:{self.classical.mode}"
        return cmd.clamped(*self.limits)
