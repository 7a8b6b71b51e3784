"""World maps: geometric primitives, occupancy grids, moving obstacles, and their loaders.

Frames and units: every coordinate is in the map frame, metres; yaw in radians, counter-clockwise from +x.
A map is a frozen :class:`WorldMap`. It comes from

* a built-in or user YAML world (:func:`load_world_yaml`), which may reference a grid;
* a ROS map_server map, PGM (or any image Pillow reads) + YAML (:func:`load_ros_map`);
* a Moving AI benchmark ``.map`` file (:func:`load_movingai_map`).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np

from hybridnav.config import ConfigError, Range, from_mapping, read_yaml
from hybridnav.errors import HybridnavError

Vec2 = tuple[float, float]

#: the largest side of a map's bounds (m): a building, not a country
MAX_SPAN_M = 10_000.0


class MapError(HybridnavError, ValueError):
    """A map file or map description is malformed; the message names the file and the problem."""


@dataclass(frozen=True)
class Box:
    """A solid rectangle: centre (m), full size (length along yaw, width) (m), yaw (rad)."""

    center: Vec2
    size: Vec2
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if self.size[0] <= 0 or self.size[1] <= 0:
            raise ConfigError(f"box size must be positive, got {self.size}")


@dataclass(frozen=True)
class Circle:
    """A solid disc (a cylinder seen from above): centre (m), radius (m)."""

    center: Vec2
    radius: float

    def __post_init__(self) -> None:
        if self.radius <= 0:
            raise ConfigError(f"circle radius must be positive, got {self.radius}")


@dataclass(frozen=True)
class Polygon:
    """A solid simple polygon given by its vertices (m), in either winding order."""

    vertices: tuple[Vec2, ...]

    def __post_init__(self) -> None:
        if len(self.vertices) < 3:
            raise ConfigError(f"a polygon needs at least 3 vertices, got {len(self.vertices)}")


@dataclass(frozen=True)
class LineString:
    """Thin walls along a polyline (m); ``closed`` joins the last vertex to the first."""

    vertices: tuple[Vec2, ...]
    closed: bool = False

    def __post_init__(self) -> None:
        if len(self.vertices) < 2:
            raise ConfigError(f"a line string needs at least 2 vertices, got {len(self.vertices)}")


@dataclass(frozen=True)
class Motion:
    """How a moving obstacle moves.

    * ``orbit``: about ``center`` on a circle of ``radius`` (m), one turn per ``period_s`` (s), starting at
      ``phase_deg``; positive period is counter-clockwise.
    * ``waypoints``: along the closed loop ``waypoints`` at ``speed_mps``.
    * ``random_walk``: at ``speed_mps`` with heading noise ``turn_std_deg`` (deg per sqrt(s)), reflected
      at the edges of ``region`` [xmin, ymin, xmax, ymax]; the start is random in the region when the
      obstacle has no ``start``.
    """

    type: Literal["orbit", "waypoints", "random_walk"]
    center: Vec2 = (0.0, 0.0)
    radius: float = 1.0
    period_s: float = 40.0
    phase_deg: float = 0.0
    waypoints: tuple[Vec2, ...] = ()
    speed_mps: float = 0.2
    turn_std_deg: float = 60.0
    region: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.type == "orbit" and self.period_s == 0:
            raise ConfigError("orbit period_s must not be 0")
        if self.type == "waypoints" and len(self.waypoints) < 2:
            raise ConfigError("a waypoints motion needs at least 2 waypoints")
        if self.speed_mps < 0:
            raise ConfigError(f"speed_mps must be >= 0, got {self.speed_mps}")


@dataclass(frozen=True)
class MovingObstacle:
    """A moving circle (``radius``) or box (``size``, ``yaw``) driven by ``motion``."""

    shape: Literal["circle", "box"]
    motion: Motion
    radius: float = 0.15
    size: Vec2 = (0.3, 0.3)
    start: Vec2 | None = None
    yaw: float = 0.0


@dataclass(frozen=True)
class OccupancyGrid:
    """An occupancy grid in ROS conventions.

    ``data`` (H, W) int8: -1 unknown, 0..100 occupancy probability in percent (trinary maps hold 0 and 100).
    Row 0 is the bottom row: cell (row j, column i) covers x in origin_x + [i, i+1) * resolution and
    y in origin_y + [j, j+1) * resolution (before the origin yaw rotation), as nav_msgs/OccupancyGrid.
    """

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    occupied_percent: int = 65
    source: str = ""

    def __post_init__(self) -> None:
        if self.data.ndim != 2 or self.data.size == 0:
            raise MapError(f"{self.source or 'grid'}: occupancy data must be a non-empty 2-D array")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise MapError(f"{self.source or 'grid'}: resolution must be positive and finite, got {self.resolution}")
        if not all(math.isfinite(v) for v in self.origin):
            raise MapError(f"{self.source or 'grid'}: origin must be finite, got {self.origin}")

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.data.shape[0]), int(self.data.shape[1]))

    def occupied_mask(self, unknown_is_occupied: bool = True) -> np.ndarray:
        """Boolean (H, W): True where a robot cannot be (occupied, and unknown if asked)."""
        occ = self.data >= self.occupied_percent
        if unknown_is_occupied:
            occ |= self.data < 0
        return np.asarray(occ)

    def extent(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds [xmin, ymin, xmax, ymax] of the grid in the map frame (m)."""
        h, w = self.shape
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        xs, ys = [], []
        for gx, gy in ((0, 0), (w, 0), (0, h), (w, h)):
            xs.append(x0 + c * gx * self.resolution - s * gy * self.resolution)
            ys.append(y0 + s * gx * self.resolution + c * gy * self.resolution)
        return (min(xs), min(ys), max(xs), max(ys))


@dataclass(frozen=True)
class GridRef:
    """A YAML world's reference to a grid file, relative to the YAML file."""

    ros_map: str | None = None
    movingai: str | None = None
    resolution: float = 1.0
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class WorldMap:
    """A static world plus moving obstacles: what the simulator, planners and renderers share.

    ``bounds`` [xmin, ymin, xmax, ymax] (m) is the drawn area and the default spawn region.
    ``env_defaults`` holds environment overrides the map suggests (e.g. its robot's LiDAR).
    ``reward_scheme`` names the paper's reward scheme: ``"map1"`` (distance + angle + action) or
    ``"obstacles"`` (those plus the scan penalty, maps 2-3).
    """

    name: str
    bounds: tuple[float, float, float, float]
    boxes: tuple[Box, ...] = ()
    circles: tuple[Circle, ...] = ()
    polygons: tuple[Polygon, ...] = ()
    lines: tuple[LineString, ...] = ()
    moving: tuple[MovingObstacle, ...] = ()
    grid: OccupancyGrid | None = None
    unknown_is_occupied: bool = True
    spawn_region: tuple[float, float, float, float] | None = None
    env_defaults: Mapping[str, Any] = field(default_factory=dict)
    reward_scheme: Literal["map1", "obstacles"] = "obstacles"
    description: str = ""
    attribution: str = ""

    def __post_init__(self) -> None:
        for what, quad in (("bounds", self.bounds), ("spawn_region", self.spawn_region)):
            if quad is None:
                continue
            x0, y0, x1, y1 = quad
            if not (x1 > x0 and y1 > y0):
                raise MapError(f"map {self.name!r}: {what} must be [xmin, ymin, xmax, ymax] with max > min")
            if not (x1 - x0 <= MAX_SPAN_M and y1 - y0 <= MAX_SPAN_M):
                raise MapError(
                    f"map {self.name!r}: {what} span {x1 - x0:.3g} x {y1 - y0:.3g} m; at most {MAX_SPAN_M:g} m a side"
                )

    def with_wandering_obstacles(self, speed_mps: float | None = None, seed_region: bool = True) -> WorldMap:
        """A copy whose moving obstacles random-walk inside the bounds instead of their own motion."""
        moving = []
        for m in self.moving:
            motion = Motion(
                type="random_walk",
                speed_mps=speed_mps if speed_mps is not None else max(m.motion.speed_mps, 0.15),
                region=self.bounds if seed_region else m.motion.region,
            )
            moving.append(dataclasses.replace(m, motion=motion, start=None))
        return dataclasses.replace(self, name=self.name + "_wander", moving=tuple(moving))


# ------------------------------------------------------------------------------------------------------------
# loaders
# ------------------------------------------------------------------------------------------------------------


def _read_pnm(path: pathlib.Path) -> np.ndarray:
    """Read a binary (P5) or ASCII (P2) PGM file into an (H, W) uint8/uint16 array, row 0 = top."""
    raw = path.read_bytes()
    if len(raw) < 2 or raw[:2] not in (b"P5", b"P2"):
        raise MapError(f"{path}: not a PGM file (magic {raw[:2]!r}, expected b'P5' or b'P2')")
    tokens: list[bytes] = []
    pos = 2
    while len(tokens) < 3:
        while pos < len(raw) and raw[pos : pos + 1].isspace():
            pos += 1
        if pos >= len(raw):
            raise MapError(f"{path}: PGM header is truncated (need width, height and maxval)")
        if raw[pos : pos + 1] == b"#":
            while pos < len(raw) and raw[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(raw) and not raw[pos : pos + 1].isspace():
            pos += 1
        tokens.append(raw[start:pos])
    try:
        w, h, maxval = (int(t) for t in tokens)
    except ValueError as e:
        raise MapError(f"{path}: PGM header is malformed: {tokens!r}") from e
    if w <= 0 or h <= 0 or not 0 < maxval < 65536:
        raise MapError(f"{path}: PGM header has bad values width={w} height={h} maxval={maxval}")
    pos += 1  # the single whitespace after maxval
    if raw[:2] == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
        need = w * h * dtype.itemsize
        body = raw[pos : pos + need]
        if len(body) < need:
            raise MapError(f"{path}: PGM data is truncated: expected {need} bytes for {w}x{h}, found {len(body)}")
        img = np.frombuffer(body, dtype=dtype).reshape(h, w)
    else:
        values = raw[pos:].split()
        if len(values) < w * h:
            raise MapError(f"{path}: PGM data is truncated: expected {w * h} values, found {len(values)}")
        img = np.array([int(v) for v in values[: w * h]], dtype=np.int64).reshape(h, w)
    scaled = img.astype(np.float64) * (255.0 / maxval)
    return np.asarray(np.round(scaled), dtype=np.uint8)


def _read_image(path: pathlib.Path) -> np.ndarray:
    if not path.exists():
        raise MapError(f"map image {path} does not exist")
    if path.suffix.lower() in (".pgm", ".pnm"):
        return _read_pnm(path)
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("L"), dtype=np.uint8)
    except (UnidentifiedImageError, OSError) as e:
        raise MapError(f"{path}: cannot read the map image: {e}") from e


@dataclass(frozen=True)
class RosMapFile:
    """A ROS map_server map YAML, field by field (what :func:`load_ros_map` checks it against)."""

    #: the image file, relative to the YAML file
    image: str
    #: cell size (m)
    resolution: Annotated[float, Range(0.0, 1000.0, lo_open=True)]
    #: the pose [x (m), y (m), yaw (rad)] of the lower-left pixel in the map frame
    origin: tuple[float, float, float]
    negate: Literal[0, 1] = 0
    occupied_thresh: Annotated[float, Range(0.0, 1.0)] = 0.65
    free_thresh: Annotated[float, Range(0.0, 1.0)] = 0.196
    mode: Literal["trinary", "scale", "raw"] = "trinary"


def load_ros_map(yaml_path: str | pathlib.Path) -> OccupancyGrid:
    """Load a ROS map_server map (YAML + image), applying negate, thresholds and the mode as map_server does.

    ``p = (255 - v) / 255`` (or ``v / 255`` when ``negate``); trinary (default): occupied (100) if
    p > occupied_thresh, free (0) if p < free_thresh, else unknown (-1); ``scale``: values in between
    become 0..99 percent; ``raw``: the pixel value itself.
    """
    yaml_path = pathlib.Path(yaml_path)
    meta = read_yaml(yaml_path, "map YAML", MapError)
    if not isinstance(meta, dict):
        raise MapError(f"{yaml_path}: the map YAML must be a mapping with image, resolution and origin")
    try:
        spec = from_mapping(RosMapFile, meta, where=str(yaml_path))
    except ConfigError as e:
        raise MapError(str(e)) from None
    if not spec.free_thresh <= spec.occupied_thresh:
        raise MapError(
            f"{yaml_path}: need free_thresh <= occupied_thresh, got free_thresh {spec.free_thresh}, "
            f"occupied_thresh {spec.occupied_thresh}"
        )
    resolution, origin, negate, mode = spec.resolution, spec.origin, spec.negate, spec.mode
    occ_th, free_th, image = spec.occupied_thresh, spec.free_thresh, spec.image
    img = _read_image(yaml_path.parent / image)
    img = img[::-1]  # image row 0 is the top; grid row 0 is the bottom
    v = img.astype(np.float64)
    if mode == "raw":
        data = np.clip(v, -1, 100).astype(np.int8)
    else:
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        data = np.full(img.shape, -1, dtype=np.int8)
        data[p > occ_th] = 100
        data[p < free_th] = 0
        if mode == "scale":
            mid = (p >= free_th) & (p <= occ_th)
            ratio = (p[mid] - free_th) / max(occ_th - free_th, 1e-9)
            data[mid] = np.round(99 * ratio).astype(np.int8)
    return OccupancyGrid(
        data=data,
        resolution=resolution,
        origin=(origin[0], origin[1], origin[2]),
        occupied_percent=65 if mode != "trinary" else 100,
        source=str(yaml_path),
    )


def load_movingai_map(path: str | pathlib.Path, resolution: float = 1.0) -> OccupancyGrid:
    """Load a Moving AI ``.map`` file as a trinary grid ('.', 'G', 'S' free; everything else occupied).

    The file's row 0 is the top; the grid's row 0 is the bottom, so file cell (x, y) is grid cell
    (row H-1-y, column x). Origin (0, 0); ``resolution`` metres per cell.
    """
    path = pathlib.Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise MapError(f"{path}: cannot read the Moving AI map: {e}") from e
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0]] = parts[1]
        elif parts:
            raise MapError(f"{path}: malformed header line {i + 1}: {lines[i]!r}")
        i += 1
    if i >= len(lines):
        raise MapError(f"{path}: no 'map' line; not a Moving AI map")
    try:
        h, w = int(header["height"]), int(header["width"])
    except (KeyError, ValueError) as e:
        raise MapError(f"{path}: header needs integer 'height' and 'width'") from e
    if h < 1 or w < 1:
        raise MapError(f"{path}: height and width must be >= 1, got {h} x {w}")
    rows = lines[i + 1 : i + 1 + h]
    if len(rows) < h or any(len(r) < w for r in rows):
        raise MapError(f"{path}: expected {h} rows of {w} cells after 'map'")
    chars = np.array([list(r[:w]) for r in rows])
    free = np.isin(chars, [".", "G", "S"])
    data = np.where(free, 0, 100).astype(np.int8)[::-1].copy()
    return OccupancyGrid(data=data, resolution=resolution, origin=(0.0, 0.0, 0.0), source=str(path))


def grid_world(grid: OccupancyGrid, name: str, **kwargs: Any) -> WorldMap:
    """A world made of an occupancy grid alone; bounds are the grid's extent."""
    return WorldMap(name=name, bounds=grid.extent(), grid=grid, **kwargs)


@dataclass(frozen=True)
class WorldFile:
    """The YAML world format (see ``world/data/map2.yaml``), field by field: what :func:`world_from_dict` checks a
    file against before it builds the :class:`WorldMap`. Coordinates in the map frame (m)."""

    #: the map's name (default: the file's name)
    name: str | None = None
    description: str = ""
    attribution: str = ""
    #: [xmin, ymin, xmax, ymax] (m): the drawn area and the default spawn region (default: the grid's extent)
    bounds: tuple[float, float, float, float] | None = None
    boxes: tuple[Box, ...] = ()
    circles: tuple[Circle, ...] = ()
    polygons: tuple[Polygon, ...] = ()
    lines: tuple[LineString, ...] = ()
    moving: tuple[MovingObstacle, ...] = ()
    #: an occupancy grid under the primitives (a ROS map_server YAML or a Moving AI map, relative to the file)
    grid: GridRef | None = None
    #: whether the grid's unknown cells are walls
    unknown_is_occupied: bool = True
    #: [xmin, ymin, xmax, ymax] (m) where starts and targets are drawn (default: the bounds)
    spawn_region: tuple[float, float, float, float] | None = None
    #: env settings this map implies (sections of :class:`hybridnav.envs.config.EnvConfig`)
    env_defaults: dict[str, Any] = field(default_factory=dict)
    #: the paper's reward of map 1 (no obstacle terms) or of maps 2 and 3
    reward_scheme: Literal["map1", "obstacles"] = "obstacles"


def world_from_dict(data: Mapping[str, Any], base_dir: pathlib.Path | None = None, where: str = "world") -> WorldMap:
    """Build a :class:`WorldMap` from the YAML world format (:class:`WorldFile`); every field is checked against
    its declared type first (a key given as null takes its default)."""
    if not isinstance(data, Mapping):
        raise MapError(f"{where}: a world must be a mapping")
    spec = from_mapping(WorldFile, {k: v for k, v in data.items() if v is not None}, where=where)
    grid = None
    if spec.grid is not None:
        ref = spec.grid
        base = base_dir or pathlib.Path(".")
        if ref.ros_map:
            grid = load_ros_map(base / ref.ros_map)
        elif ref.movingai:
            grid = load_movingai_map(base / ref.movingai, resolution=ref.resolution)
            grid = dataclasses.replace(grid, origin=ref.origin)
        else:
            raise ConfigError(f"{where}.grid: give ros_map or movingai")
    bounds = spec.bounds
    if bounds is None:
        if grid is None:
            raise ConfigError(f"{where}: bounds [xmin, ymin, xmax, ymax] is required for a world without a grid")
        bounds = grid.extent()
    return WorldMap(
        name=spec.name if spec.name is not None else where,
        bounds=bounds,
        boxes=spec.boxes,
        circles=spec.circles,
        polygons=spec.polygons,
        lines=spec.lines,
        moving=spec.moving,
        grid=grid,
        unknown_is_occupied=spec.unknown_is_occupied,
        spawn_region=spec.spawn_region,
        env_defaults=dict(spec.env_defaults),
        reward_scheme=spec.reward_scheme,
        description=spec.description,
        attribution=spec.attribution,
    )


def load_world_yaml(path: str | pathlib.Path) -> WorldMap:
    """Load a YAML world file (primitives, moving obstacles, an optional grid reference)."""
    path = pathlib.Path(path)
    data = read_yaml(path, "world YAML", MapError)
    return world_from_dict(data, base_dir=path.parent, where=str(path.name))
