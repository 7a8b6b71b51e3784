"""The robot a navigator drives: its body (footprint, velocity limits), its sensors and its control period.

:class:`RobotConfig` is what every navigator is built from (:mod:`hybridnav.navigation.factory`), in the simulator
and on a robot alike; the simulator's :class:`~hybridnav.sim.config.EnvConfig` holds the same parts and gives its
robot with :meth:`~hybridnav.sim.config.EnvConfig.robot_config`. Defaults: a TurtleBot3 Burger (the paper's
robot) with its LDS-01 LiDAR and a 60-degree camera.

Frames and units: the robot frame has x forward, y left, angles counter-clockwise from x (rad); lengths in m,
velocities in m/s and rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np

from hybridnav.config import (
    ConfigError,
    Range,
    from_mapping,
    read_yaml,
    to_dict,
    unknown_key_error,
    unknown_name_message,
)
from hybridnav.types import Twist

#: a point of a robot's outline or a sensor mount in the robot frame (m): within 100 m of its centre
Coordinate = Annotated[float, Range(-100.0, 100.0)]


def _polygon_area(pts: np.ndarray) -> float:
    """Signed area (m^2) of the polygon ``pts`` (n, 2): positive counter-clockwise."""
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _segments_cross(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> bool:
    """Whether the closed segments p-q and r-s share a point."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2, d3, d4 = orient(r, s, p), orient(r, s, q), orient(p, q, r), orient(p, q, s)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True

    def on(a: np.ndarray, b: np.ndarray, c: np.ndarray, o: float) -> bool:
        return o == 0 and min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    return on(r, s, p, d1) or on(r, s, q, d2) or on(p, q, r, d3) or on(p, q, s, d4)


def _outline_distance(points: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) from points (..., 2) to the outline of the polygon ``V`` (n, 2), and whether each lies inside
    it (an odd number of edges cross the ray to +x)."""
    p = np.asarray(points, dtype=np.float64)
    a, b = V, np.roll(V, -1, axis=0)
    ab = b - a
    q = p[..., None, :] - a  # (..., n, 2)
    t = np.clip(np.sum(q * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    d = np.min(np.hypot(q[..., 0] - t * ab[:, 0], q[..., 1] - t * ab[:, 1]), axis=-1)
    y0, y1 = a[:, 1], b[:, 1]
    py = p[..., None, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[:, 0] + (py - y0) * ab[:, 0] / (y1 - y0)
    cross = ((y0 > py) != (y1 > py)) & (p[..., None, 0] < xc)
    return d, (np.sum(cross, axis=-1) % 2) == 1


@dataclass(frozen=True)
class BodyConfig:
    """The robot's body: its footprint, drive and velocity limits (TurtleBot3 Burger defaults).

    The footprint is a circle of ``radius_m`` about the robot centre, or, when ``footprint`` is given, that simple
    polygon (vertices [x, y] in the robot frame, m, in order; the centre must lie inside it): then
    :attr:`inscribed_radius_m` and :attr:`circumscribed_radius_m` are the polygon's, as Nav2 computes them, and
    ``radius_m`` is not used.
    """

    #: the profile's name, recorded in results and policy files
    name: str = "turtlebot3_burger"
    radius_m: float = 0.105
    #: polygon footprint [[x, y], ...] in the robot frame (m); None: the circle of ``radius_m``
    footprint: tuple[tuple[Coordinate, Coordinate], ...] | None = None
    #: how it drives; "differential": v along the heading and a yaw rate w (skid-steer four-wheel drives too)
    drive: Literal["differential"] = "differential"
    #: front-rear axle distance and left-right wheel distance (m), for the record (0: not given)
    wheel_base_m: float = 0.0
    track_m: float = 0.160
    min_v_mps: float = -0.22
    max_v_mps: float = 0.22
    max_w_radps: float = 2.5
    #: acceleration limits; 0 means unlimited (the command is applied at once)
    acc_lim_v_mps2: float = 0.0
    acc_lim_w_radps2: float = 0.0

    def __post_init__(self) -> None:
        if self.radius_m <= 0:
            raise ConfigError(f"robot.radius_m must be > 0, got {self.radius_m}")
        if self.footprint is not None:
            self._check_footprint()
        if self.wheel_base_m < 0 or self.track_m < 0:
            raise ConfigError("robot.wheel_base_m and robot.track_m must be >= 0 (0 = not given)")
        if not self.min_v_mps <= self.max_v_mps:
            raise ConfigError(f"robot.min_v_mps ({self.min_v_mps}) must be <= max_v_mps ({self.max_v_mps})")
        if self.max_w_radps <= 0:
            raise ConfigError(f"robot.max_w_radps must be > 0, got {self.max_w_radps}")
        if self.acc_lim_v_mps2 < 0 or self.acc_lim_w_radps2 < 0:
            raise ConfigError("robot acceleration limits must be >= 0 (0 = unlimited)")

    def _check_footprint(self) -> None:
        pts = np.asarray(self.footprint, dtype=np.float64)
        n = len(pts)
        if n < 3:
            raise ConfigError(f"robot.footprint needs at least 3 vertices [x, y], got {n}")
        if n > 32:
            raise ConfigError(f"robot.footprint has {n} vertices; at most 32 are supported")
        for i in range(n):
            for j in range(i + 1, n):
                if j == i + 1 or (i == 0 and j == n - 1):
                    continue
                if _segments_cross(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                    raise ConfigError(
                        f"robot.footprint edges {i} and {j} cross; give the vertices in order around the outline"
                    )
        if abs(_polygon_area(pts)) < 1e-6:
            raise ConfigError("robot.footprint encloses no area; give its vertices [x, y] (m) in order")
        if self.inscribed_radius_m <= 0:
            raise ConfigError("robot.footprint must contain the robot centre (0, 0) strictly inside it")

    @property
    def polygon(self) -> np.ndarray:
        """The footprint polygon (n, 2) float64 in the robot frame (m), counter-clockwise; (0, 2) for a circle."""
        if self.footprint is None:
            return np.zeros((0, 2), dtype=np.float64)
        pts = np.asarray(self.footprint, dtype=np.float64)
        return pts[::-1].copy() if _polygon_area(pts) < 0 else pts.copy()

    def padded_polygon(self, padding_m: float) -> np.ndarray:
        """The footprint polygon (n, 2, counter-clockwise, robot frame) grown by ``padding_m`` (m): every edge moved
        out by that much along its normal, corners mitred (Nav2's footprint_padding); (0, 2) for a circle."""
        pts = self.polygon
        if len(pts) == 0 or padding_m == 0:
            return pts
        e = np.roll(pts, -1, axis=0) - pts
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]  # outward (CCW)
        n_in, n_out = np.roll(nrm, 1, axis=0), nrm  # the normals of the edges meeting at each vertex
        out: np.ndarray = pts + padding_m * (n_in + n_out) / (1.0 + np.sum(n_in * n_out, axis=1))[:, None]
        return out

    def distance_to(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) from points (..., 2) in the robot frame to the body: 0 inside it, else to its outline."""
        p = np.asarray(points, dtype=np.float64)
        if self.footprint is None:
            return np.maximum(np.hypot(p[..., 0], p[..., 1]) - self.radius_m, 0.0)
        d, inside = _outline_distance(p, self.polygon)
        return np.where(inside, 0.0, d)

    @property
    def inscribed_radius_m(self) -> float:
        """Radius (m) of the largest circle about the centre inside the footprint (Nav2's inscribed radius)."""
        if self.footprint is None:
            return self.radius_m
        d, inside = _outline_distance(np.zeros(2), self.polygon)
        return float(d) if bool(inside) else 0.0

    @property
    def circumscribed_radius_m(self) -> float:
        """Radius (m) of the smallest circle about the centre that holds the footprint."""
        if self.footprint is None:
            return self.radius_m
        return float(np.max(np.hypot(self.polygon[:, 0], self.polygon[:, 1])))

    @property
    def limits(self) -> tuple[float, float, float]:
        """(min_v m/s, max_v m/s, max_w rad/s), the arguments of :meth:`Twist.clamped`."""
        return (self.min_v_mps, self.max_v_mps, self.max_w_radps)

    def clamp(self, cmd: Twist) -> Twist:
        """``cmd`` within the limits (NaN becomes 0)."""
        return cmd.clamped(self.min_v_mps, self.max_v_mps, self.max_w_radps)

    def to_action(self, cmd: Twist) -> np.ndarray:
        """The normalized action in [-1, 1]^2 (float32) that the simulator scales back to ``cmd`` (inverse of
        the paper's Eq. 1), after clamping ``cmd`` to the limits."""
        c = self.clamp(cmd)
        lo, hi = self.min_v_mps, self.max_v_mps
        a_v = float(np.clip(2.0 * (c.v - lo) / (hi - lo) - 1.0, -1.0, 1.0)) if hi > lo else 0.0
        return np.array([a_v, c.w / self.max_w_radps], dtype=np.float32)

    def from_action(self, action: np.ndarray) -> Twist:
        """Eq. 1: a normalized action in [-1, 1]^2 scaled to the limits (m/s, rad/s)."""
        a0 = float(np.clip(action[0], -1.0, 1.0))
        a1 = float(np.clip(action[1], -1.0, 1.0))
        lo, hi = self.min_v_mps, self.max_v_mps
        return Twist(lo + (a0 + 1.0) * 0.5 * (hi - lo), a1 * self.max_w_radps)


@dataclass(frozen=True)
class LidarConfig:
    """2D LiDAR at the robot centre (LDS-01 defaults: 0.12-3.5 m).

    Beam angles, in the robot frame (counter-clockwise from the heading): a full circle (fov 360 deg) has
    beam i at 2*pi*i/beams, beam 0 straight ahead, as the LDS-01's LaserScan; a partial field of view spans
    -fov/2 .. +fov/2 with both ends included.
    Readings below ``min_range_m``, beyond ``max_range_m``, and random dropouts read as ``no_return``:
    ``"inf"`` (ROS LaserScan convention) or ``"zero"`` (what many drivers, the LDS-01's included, send).
    """

    beams: Annotated[int, Range(1, 10_000)] = 24
    fov_deg: float = 360.0
    min_range_m: float = 0.12
    max_range_m: float = 3.5
    noise_std_m: float = 0.0
    dropout_prob: float = 0.0
    no_return: Literal["inf", "zero"] = "inf"
    height_m: float = 0.17
    #: where the LiDAR sits in the robot frame (m); its beams start there, angles as above (no mount yaw)
    mount_x_m: float = 0.0
    mount_y_m: float = 0.0

    def __post_init__(self) -> None:
        if self.beams < 1:
            raise ConfigError(f"lidar.beams must be >= 1, got {self.beams}")
        if not 0 < self.fov_deg <= 360:
            raise ConfigError(f"lidar.fov_deg must be in (0, 360], got {self.fov_deg}")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ConfigError("lidar ranges need 0 <= min_range_m < max_range_m")
        if self.noise_std_m < 0 or not 0 <= self.dropout_prob <= 1:
            raise ConfigError("lidar.noise_std_m must be >= 0 and dropout_prob in [0, 1]")


@dataclass(frozen=True)
class CameraConfig:
    """Forward pinhole camera ``mount_x_m`` ahead of the robot centre, optical axis along the heading, level."""

    #: image size (px)
    width: Annotated[int, Range(8, 4096)] = 160
    height: Annotated[int, Range(8, 4096)] = 120
    hfov_deg: float = 60.0
    height_m: float = 0.12
    #: height of walls and obstacles as drawn (m); all are taller than the camera
    wall_height_m: float = 0.5
    #: the camera's distance ahead of the robot centre (m)
    mount_x_m: float = 0.0

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ConfigError(f"camera resolution must be at least 8x8, got {self.width}x{self.height}")
        if not 1 <= self.hfov_deg < 179:
            raise ConfigError(f"camera.hfov_deg must be in [1, 179), got {self.hfov_deg}")
        if not 0 < self.height_m < self.wall_height_m:
            raise ConfigError("camera.height_m must be in (0, wall_height_m)")


@dataclass(frozen=True)
class RobotConfig:
    """The whole robot as a navigator sees it: body, LiDAR, camera and the control period.

    ``from_mapping(RobotConfig, {...})`` and :meth:`from_env_defaults` build it from YAML-style mappings (the keys
    of :class:`~hybridnav.sim.config.EnvConfig`: ``robot`` = the body, ``lidar``, ``camera``, ``dt_s``)."""

    body: BodyConfig = field(default_factory=BodyConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    #: control period (s): one command per period
    dt_s: float = 0.1

    def __post_init__(self) -> None:
        if not self.dt_s > 0:
            raise ConfigError(f"dt_s must be > 0, got {self.dt_s}")

    @property
    def name(self) -> str:
        """The robot profile's name (``body.name``)."""
        return self.body.name

    @property
    def radius_m(self) -> float:
        """Footprint radius (m): the circle's, or a polygon's circumscribed radius."""
        return self.body.circumscribed_radius_m

    @property
    def inscribed_radius_m(self) -> float:
        """The footprint's inscribed radius (m)."""
        return self.body.inscribed_radius_m

    @property
    def limits(self) -> tuple[float, float, float]:
        """(min_v m/s, max_v m/s, max_w rad/s)."""
        return self.body.limits

    @property
    def hfov_rad(self) -> float:
        """The camera's horizontal field of view (rad)."""
        return float(np.radians(self.camera.hfov_deg))

    @staticmethod
    def from_env_defaults(defaults: Mapping[str, Any] | None, beams: int | None = None) -> RobotConfig:
        """The robot a map's ``env_defaults`` describe (its ``robot``, ``lidar``, ``camera``, ``dt_s``; other keys
        are the simulator's and ignored here), with the LiDAR's beam count set to ``beams`` if given."""
        d = dict(defaults or {})
        data: dict[str, Any] = {
            "body": d.get("robot", {}),
            "lidar": dict(d.get("lidar", {})),
            "camera": d.get("camera", {}),
        }
        if "dt_s" in d:
            data["dt_s"] = d["dt_s"]
        if beams is not None:
            data["lidar"]["beams"] = beams
        return from_mapping(RobotConfig, data)


#: the paper's robot: TurtleBot3 Burger (r 0.105 m, 0.22 m/s, 2.5 rad/s), LDS-01 LiDAR, 10 Hz control
TURTLEBOT3_BURGER = RobotConfig()

# ---------------------------------------------------------------------------------------------- profiles

#: the keys of a robot profile file; robot / lidar / camera / dt_s are those of the simulator's EnvConfig
PROFILE_KEYS = ("description", "robot", "lidar", "camera", "dt_s")
DEFAULT_PROFILE = "turtlebot3_burger"


def profile_dir() -> Path:
    """The folder of the shipped robot profiles (``<name>.yaml``, sources in ``SOURCE.md``)."""
    return Path(__file__).resolve().parent / "profiles"


def profile_names() -> list[str]:
    """The shipped robot profiles (``jackal``, ``limo``, ``turtlebot3_burger``)."""
    return sorted(p.stem for p in profile_dir().glob("*.yaml"))


def load_profile(name_or_file: str) -> dict[str, Any]:
    """A robot profile as env settings (``robot``, ``lidar``, ``camera``, ``dt_s``): a shipped profile's name, or
    a YAML file of the same layout (``profiles/limo.yaml`` is an example). Checked in full; a wrong key or value
    raises :class:`ConfigError` naming the file and the key. A file without ``robot.name`` is named after it."""
    path = profile_dir() / f"{name_or_file}.yaml"
    if not (name_or_file in profile_names() and path.is_file()):
        path = Path(name_or_file)
        if not path.is_file() and (path.suffix in (".yaml", ".yml") or "/" in name_or_file):
            raise ConfigError(
                f"robot profile file {name_or_file} does not exist (shipped: {', '.join(profile_names())})"
            )
        if not path.is_file():
            hint = unknown_name_message("robot", name_or_file, profile_names())
            raise ConfigError(f"{hint}; or give a robot profile YAML file (see profiles/limo.yaml)")
    data = read_yaml(path, "robot profile")
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: a robot profile is a mapping with keys {', '.join(PROFILE_KEYS)}")
    for key in data:
        if key not in PROFILE_KEYS:
            raise unknown_key_error(key, f"robot profile {path}", PROFILE_KEYS)
    out: dict[str, Any] = {k: data[k] for k in ("robot", "lidar", "camera", "dt_s") if k in data}
    for key in ("robot", "lidar", "camera"):
        if not isinstance(out.get(key, {}), Mapping):
            raise ConfigError(f"{path}: {key} must be a mapping of its settings")
    out["robot"] = {"name": path.stem, **dict(out.get("robot") or {})}
    try:
        RobotConfig.from_env_defaults(out)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
    return out


def profile_settings(name_or_file: str | None) -> dict[str, Any]:
    """The env settings of a robot profile (:func:`load_profile`) for a run whose method chooses the LiDAR's beam
    count itself (its ``lidar.beams`` left out); {} for None."""
    if not name_or_file:
        return {}
    prof = load_profile(name_or_file)
    if "lidar" in prof:
        prof["lidar"] = {k: v for k, v in prof["lidar"].items() if k != "beams"}
    return prof


def robot_profile(name_or_file: str) -> RobotConfig:
    """The :class:`RobotConfig` of a robot profile (see :func:`load_profile`)."""
    return RobotConfig.from_env_defaults(load_profile(name_or_file))


def robot_summary(robot: RobotConfig) -> dict[str, Any]:
    """What result files and policy files record of a robot: its name and everything a policy depends on."""
    return {
        "name": robot.name,
        "body": to_dict(robot.body),
        "lidar": to_dict(robot.lidar),
        "camera": to_dict(robot.camera),
        "dt_s": robot.dt_s,
    }


#: the fields of :func:`robot_summary` a trained policy depends on (what it observed and how it was driven)
POLICY_ROBOT_FIELDS = (
    ("body", "radius_m"),
    ("body", "footprint"),
    ("body", "min_v_mps"),
    ("body", "max_v_mps"),
    ("body", "max_w_radps"),
    ("lidar", "fov_deg"),
    ("lidar", "min_range_m"),
    ("lidar", "max_range_m"),
    ("lidar", "mount_x_m"),
    ("lidar", "mount_y_m"),
    ("camera", "hfov_deg"),
    ("camera", "mount_x_m"),
    ("dt_s",),
)


def robot_differences(trained: Mapping[str, Any], robot: RobotConfig) -> list[str]:
    """How ``robot`` differs from the robot a policy was trained for (its recorded :func:`robot_summary`), as
    ``"field: trained -> now"`` lines; empty when they agree on every field the policy depends on."""
    now = robot_summary(robot)
    out = []
    for path in POLICY_ROBOT_FIELDS:
        a: Any = trained
        b: Any = now
        for k in path:
            a = a.get(k) if isinstance(a, Mapping) else None
            b = b.get(k) if isinstance(b, Mapping) else None
        if isinstance(a, list | tuple) or isinstance(b, list | tuple):
            same = a is not None and b is not None and np.allclose(np.asarray(a, float), np.asarray(b, float))
        elif isinstance(a, int | float) and isinstance(b, int | float):
            same = math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
        else:
            same = a == b
        if not same:
            out.append(f"{'.'.join(path)}: {a} -> {b}")
    return out
