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
from dataclasses import dataclass, field, replace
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
    """Everything about an evaluation that is not the method: the target position's error, the latency, how the
    map-based methods localize, how the camera methods find the target, the robot's acceleration limits.
    Recorded in every result JSON.

    ``pose`` and ``detector`` (None: the method's options decide) apply to the methods that read them;
    ``acceleration`` = (m/s^2, rad/s^2) limits of the simulated base (None: the map's, unlimited on map1-3);
    ``map_source``: the map the map-based halves plan and localize on, ``truth`` (the simulator's) or ``built``
    (the one ``hybridnav explore`` built, :mod:`hybridnav.explore.cache`), whose folder ``map_dir`` names once
    resolved."""

    name: str = "ideal"
    target_error: TargetError = field(default_factory=TargetError)
    latency: Latency = field(default_factory=Latency)
    pose: str | None = None
    detector: str | None = None
    acceleration: tuple[float, float] | None = None
    map_source: Literal["truth", "built"] = "truth"
    map_dir: str | None = None

    def __post_init__(self) -> None:
        if self.map_source not in ("truth", "built"):
            raise ConfigError(f"conditions {self.name!r}: map_source must be truth or built, got {self.map_source!r}")
        if self.acceleration is not None and not all(math.isfinite(a) and a > 0 for a in self.acceleration):
            raise ConfigError(f"conditions {self.name!r}: acceleration limits must be > 0, got {self.acceleration}")


#: today's conditions: the map-based methods get the target's exact position
IDEAL = Conditions()

#: the TurtleBot3 Burger's acceleration limits (m/s^2, rad/s^2; its Nav2 DWB parameters)
TB3_ACCELERATION = (2.5, 3.2)


def paper_conditions() -> Conditions:
    """The conditions of the paper's real robot (section 4.3): the target marked by hand (:func:`paper_target_error`,
    0.15 m per axis), localization by AMCL on the LiDAR, one control period (0.1 s) from sensing to the navigator
    plus one more, for a fifth of the periods, when a scan or frame comes late (LDS-01 at 5 Hz, YOLO on the
    robot's computer), one period from command to wheels (the base controller), the TurtleBot3's acceleration
    limits, and the shipped YOLO-v7-tiny detector (ONNX) on the camera frames."""
    return Conditions(
        name="paper",
        target_error=paper_target_error(),
        latency=Latency(sense_steps=1, act_steps=1, jitter_prob=0.2),
        pose="amcl",
        detector="onnx",
        acceleration=TB3_ACCELERATION,
    )


#: the named sets of ``--conditions``
NAMED_CONDITIONS = {"ideal": lambda: IDEAL, "paper": paper_conditions}


def named_conditions(name: str) -> Conditions:
    """``ideal`` (today's: exact target, noisy pose, no latency) or ``paper`` (:func:`paper_conditions`)."""
    from hybridnav.config import unknown_name_message

    if name not in NAMED_CONDITIONS:
        raise ConfigError(unknown_name_message("conditions", name, NAMED_CONDITIONS))
    return NAMED_CONDITIONS[name]()


def parse_map_source(text: str) -> tuple[Literal["truth", "built"], str | None]:
    """``truth``, ``built`` or ``built:DIR`` as (kind, DIR or None); anything else is a ``ConfigError``."""
    if text in ("truth", "built"):
        return text, None  # type: ignore[return-value]
    if text.startswith("built:") and len(text) > len("built:"):
        return "built", text[len("built:") :]
    raise ConfigError(f"--map-source: expected truth, built or built:DIR (a folder explore wrote), got {text!r}")


def make_conditions(
    target_error_m: float | None = None,
    latency: tuple[int, int] | None = None,
    base: Conditions = IDEAL,
    pose: str | None = None,
    detector: str | None = None,
    map_source: str | None = None,
) -> Conditions:
    """``base`` with the command-line knobs that were given (None: keep the base's): a Gaussian target error of
    ``target_error_m`` per axis (0: exact), ``latency`` = (sense, act) control periods (no jitter), the pose source
    and the detector, the map source (``truth``, ``built`` or ``built:DIR``). The name is the base's with what
    was changed, e.g. ``paper+target_error_0.3m``; :data:`IDEAL` stays ``ideal`` when nothing is set."""
    parts = []
    c = base
    if target_error_m is not None:
        if not (math.isfinite(target_error_m) and target_error_m >= 0):
            raise ConfigError(f"target error must be a finite number >= 0 m, got {target_error_m}")
        error = TargetError("gaussian", target_error_m) if target_error_m else TargetError()
        if error != c.target_error:
            c = replace(c, target_error=error)
            parts.append(f"target_error_{target_error_m:g}m")
    if latency is not None:
        sense, act = latency
        lat = Latency(sense, act)
        if lat != c.latency:
            c = replace(c, latency=lat)
            parts.append(f"latency_{sense}+{act}")
    if pose is not None and pose != c.pose:
        c = replace(c, pose=pose)
        parts.append(f"pose_{pose}")
    if detector is not None and detector != c.detector:
        c = replace(c, detector=detector)
        parts.append(f"detector_{detector}")
    if map_source is not None:
        kind, folder = parse_map_source(map_source)
        if kind != c.map_source or folder is not None:
            c = replace(c, map_source=kind, map_dir=folder)
            parts.append(f"map_{kind}")
    if not parts:
        return base
    name = "_".join(parts) if base.name == "ideal" else base.name + "+" + "_".join(parts)
    return replace(c, name=name)
