"""The conditions a navigator is evaluated under, as data: what the map-based methods are told of the target, and
how late the navigator sees the world and acts on it.

The paper's reason for the hybrid (sections 1 and 4.3.1): a map-based navigator "can only provide approximate
coordinates of the target locations ... since the actual coordinates of the target locations are estimated
manually, the real-world agent does not reach the exact positions of the targets". :class:`TargetError` is that
manual estimate: the position handed to the navigator is the true one plus an error drawn once per episode; success
stays defined by the true target.

Default size of ``paper_target_error()``: a Gaussian of 0.15 m per axis (median error 0.18 m, 95 % within 0.37 m).
Marking an object on a 0.05 m occupancy map by hand (a click in RViz on where the object appears) compounds the
map's own registration error against the building (typically 0.05-0.1 m for a SLAM map), the click on a screen
where one pixel is a few centimetres, and the object's extent (the target is 0.2 m across, so its "position" is
itself a guess at its centre): each of those is of the order of 0.05-0.15 m, together a few tens of cm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hybridnav.config import ConfigError


@dataclass(frozen=True)
class TargetError:
    """The error of the target position the map-based navigators receive (map frame, m), drawn per episode."""

    #: "none": the exact position; "gaussian": N(0, size_m^2) on each axis; "disc": uniform in a disc of radius size_m
    kind: Literal["none", "gaussian", "disc"] = "none"
    size_m: float = 0.0
    #: the marked position keeps at least this clearance from the static map (a person marks free floor, m)
    clearance_m: float = 0.05
    #: draws before giving up and marking the true position (a target in a narrow gap)
    max_draws: int = 100

    def __post_init__(self) -> None:
        if not (math.isfinite(self.size_m) and self.size_m >= 0):
            raise ConfigError(f"target error: size_m must be a finite number >= 0, got {self.size_m}")
        if self.kind != "none" and self.size_m == 0:
            raise ConfigError(f"target error {self.kind!r} needs size_m > 0 (or kind 'none')")
        if self.clearance_m < 0 or self.max_draws < 1:
            raise ConfigError("target error: clearance_m must be >= 0 and max_draws >= 1")

    @property
    def active(self) -> bool:
        return self.kind != "none"

    def offset(self, rng: np.random.Generator) -> np.ndarray:
        """One error vector (2,) in m."""
        if self.kind == "gaussian":
            return np.asarray(rng.normal(0.0, self.size_m, 2), dtype=np.float64)
        if self.kind == "disc":
            r = self.size_m * math.sqrt(float(rng.random()))
            a = 2.0 * math.pi * float(rng.random())
            return np.array([r * math.cos(a), r * math.sin(a)])
        return np.zeros(2)


def paper_target_error() -> TargetError:
    """The documented default for "estimated manually" (see the module docstring): Gaussian, 0.15 m per axis."""
    return TargetError(kind="gaussian", size_m=0.15)


@dataclass(frozen=True)
class Latency:
    """Delays between the world and the navigator, in whole control periods (0.1 s): the navigator acts on an
    observation ``sense_steps`` periods old (LiDAR and camera transport, processing), and its command reaches the
    wheels ``act_steps`` periods later (the base controller). With ``jitter_prob`` the observation of a period is
    one period older still (a late scan). Zero by default, as in the paper's Gazebo training."""

    sense_steps: int = 0
    act_steps: int = 0
    jitter_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.sense_steps < 0 or self.act_steps < 0:
            raise ConfigError(
                f"latency: sense_steps and act_steps must be >= 0, got {self.sense_steps}, {self.act_steps}"
            )
        if not 0.0 <= self.jitter_prob <= 1.0:
            raise ConfigError(f"latency: jitter_prob must be in [0, 1], got {self.jitter_prob}")

    @property
    def active(self) -> bool:
        return self.sense_steps > 0 or self.act_steps > 0 or self.jitter_prob > 0


@dataclass(frozen=True)
class Conditions:
    """Everything about an evaluation that is not the method: the target position's error and the latency.
    Recorded in every result JSON."""

    name: str = "ideal"
    target_error: TargetError = field(default_factory=TargetError)
    latency: Latency = field(default_factory=Latency)


#: today's conditions: the map-based methods get the target's exact position
IDEAL = Conditions()


def make_conditions(target_error_m: float = 0.0, latency: tuple[int, int] = (0, 0)) -> Conditions:
    """Conditions from the command-line knobs: a Gaussian target error of ``target_error_m`` per axis (0: exact)
    and ``latency`` = (sense, act) control periods; :data:`IDEAL` when both are zero. The name says what is set."""
    sense, act = latency
    if not (math.isfinite(target_error_m) and target_error_m >= 0):
        raise ConfigError(f"target error must be a finite number >= 0 m, got {target_error_m}")
    if not target_error_m and not (sense or act):
        return IDEAL
    parts = [f"target_error_{target_error_m:g}m"] if target_error_m else []
    parts += [f"latency_{sense}+{act}"] if sense or act else []
    error = TargetError("gaussian", target_error_m) if target_error_m else TargetError()
    return Conditions(name="_".join(parts), target_error=error, latency=Latency(sense, act))
