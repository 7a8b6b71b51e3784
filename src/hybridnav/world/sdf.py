"""Gazebo worlds (SDF) as maps: every model's collision geometry, flattened to the simulator's 2D shapes.

The reader walks ``<world>``'s models (nested models included), composes each collision's pose from the model's,
the link's and its own (``x y z roll pitch yaw``, each relative to its parent; a world ``<state>`` saved with the
file overrides the models' poses, as Gazebo applies it on load) and turns each collision into the shape a robot
moving on the floor meets:

- an upright ``cylinder`` is a :class:`~hybridnav.world.maps.Circle` of its radius, a ``sphere`` a circle of its
  widest section within the obstacle band, an upright ``box`` a (yawed) :class:`~hybridnav.world.maps.Box`;
- a tilted box or cylinder is the convex outline of its solid seen from above (a
  :class:`~hybridnav.world.maps.Polygon`);
- a ``plane`` is the ground and is skipped, as are shapes wholly outside the band of heights ``z_band_m`` (a
  floor tile, a lamp overhead);
- any other geometry (``mesh``, ``heightmap``, ``polyline``, ...) and ``<include>`` of a model by URI are refused
  with an error naming the model: their shape is not in the file.

Models keep their initial pose whether Gazebo would move them or not (``<static>`` is not read). The map's bounds
are the shapes' extent and ``margin_m`` around it. Units: m and rad, Gazebo's world frame (x, y on the floor).
"""

from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from hybridnav.world.maps import Box, Circle, MapError, Polygon, WorldMap

#: the heights (m) an obstacle must reach into to stand in a ground robot's way
DEFAULT_Z_BAND_M = (0.01, 2.0)
#: a rotation about x or y smaller than this (rad) counts as upright
UPRIGHT_RAD = 1e-6
#: points on a tilted cylinder's rim when its outline is taken
RIM_POINTS = 32


@dataclass(frozen=True)
class _Pose:
    """A rigid transform in 3D: rotation (3, 3) and translation (3,)."""

    rot: np.ndarray
    pos: np.ndarray

    def then(self, child: _Pose) -> _Pose:
        """This pose composed with ``child``, a pose relative to it."""
        return _Pose(self.rot @ child.rot, self.pos + self.rot @ child.pos)

    def apply(self, pts: np.ndarray) -> np.ndarray:
        """Points (n, 3) in this pose's frame, in its parent's."""
        out: np.ndarray = pts @ self.rot.T + self.pos
        return out


IDENTITY = _Pose(np.eye(3), np.zeros(3))


def pose_from_values(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> _Pose:
    """SDF's pose: a translation, and the rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes x, y, z in turn)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rot = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    return _Pose(rot, np.array([x, y, z], dtype=np.float64))


class _Reader:
    """One file's walk: where it came from (for error messages), the band, the shapes found and their extent."""

    def __init__(self, where: str, z_band_m: tuple[float, float]) -> None:
        self.where, self.band = where, z_band_m
        self.boxes: list[Box] = []
        self.circles: list[Circle] = []
        self.polygons: list[Polygon] = []
        self.extent = [math.inf, math.inf, -math.inf, -math.inf]

    def fail(self, where: str, what: str) -> MapError:
        return MapError(f"{self.where}: {where}: {what}")

    def numbers(self, el: ET.Element | None, n: int, where: str, default: tuple[float, ...]) -> tuple[float, ...]:
        if el is None or el.text is None or not el.text.strip():
            return default
        parts = el.text.split()
        try:
            vals = tuple(float(p) for p in parts)
        except ValueError:
            raise self.fail(where, f"<{el.tag}> must hold {n} numbers, got {el.text.strip()!r}") from None
        if len(vals) != n or not all(math.isfinite(v) for v in vals):
            raise self.fail(where, f"<{el.tag}> must hold {n} finite numbers, got {el.text.strip()!r}")
        return vals

    def pose(self, el: ET.Element, where: str) -> _Pose:
        """The ``<pose>`` child of ``el`` (relative to its parent; identity when absent)."""
        p = el.find("pose")
        if p is None:
            return IDENTITY
        frame = p.get("relative_to", p.get("frame", ""))
        if frame not in ("", "world", "__model__"):
            raise self.fail(
                where, f"poses relative to the frame {frame!r} are not read; give them relative to the parent"
            )
        return pose_from_values(*self.numbers(p, 6, where, (0.0,) * 6))

    def model(self, el: ET.Element, parent: _Pose, prefix: str, state: ET.Element | None) -> None:
        name = prefix + el.get("name", "?")
        where = f"model {name!r}"
        pose = self.pose(state if state is not None and state.find("pose") is not None else el, where)
        if state is not None:
            scale = self.numbers(state.find("scale"), 3, where, (1.0, 1.0, 1.0))
            if any(abs(s - 1.0) > 1e-9 for s in scale):
                raise self.fail(where, f"a scaled model (scale {scale}) is not read; scale its geometry instead")
        frame = parent.then(pose)
        for inc in el.findall("include"):
            uri = (inc.findtext("uri") or "?").strip()
            raise self.fail(where, f"<include> of {uri!r} needs Gazebo's model database; put the model in the file")
        for link in el.findall("link"):
            lwhere = f"{where} link {link.get('name', '?')!r}"
            lframe = frame.then(self.pose(link, lwhere))
            for col in link.findall("collision"):
                cwhere = f"{lwhere} collision {col.get('name', '?')!r}"
                self.collision(col, lframe.then(self.pose(col, cwhere)), cwhere)
        child_states = {c.get("name", ""): c for c in state.findall("model")} if state is not None else {}
        for sub in el.findall("model"):
            self.model(sub, frame, name + "::", child_states.get(sub.get("name", "")))

    def collision(self, col: ET.Element, frame: _Pose, where: str) -> None:
        geo = col.find("geometry")
        if geo is None or len(geo) == 0:
            return
        shape = geo[0]
        kind = shape.tag
        if kind in ("plane", "empty"):
            return  # the ground (or nothing)
        if kind == "box":
            sx, sy, sz = self.numbers(shape.find("size"), 3, where, (1.0, 1.0, 1.0))
            if min(sx, sy, sz) <= 0:
                raise self.fail(where, f"box size must be positive, got {(sx, sy, sz)}")
            self.box(frame, (sx, sy, sz))
        elif kind == "cylinder":
            r = self.numbers(shape.find("radius"), 1, where, (0.5,))[0]
            length = self.numbers(shape.find("length"), 1, where, (1.0,))[0]
            if r <= 0 or length <= 0:
                raise self.fail(where, f"cylinder radius and length must be positive, got {r}, {length}")
            self.cylinder(frame, r, length)
        elif kind == "sphere":
            r = self.numbers(shape.find("radius"), 1, where, (0.5,))[0]
            if r <= 0:
                raise self.fail(where, f"sphere radius must be positive, got {r}")
            self.sphere(frame, r)
        else:
            raise self.fail(
                where, f"{kind} geometry is not read (boxes, cylinders, spheres and planes are); replace it with those"
            )

    def in_band(self, z_lo: float, z_hi: float) -> bool:
        return z_hi > self.band[0] and z_lo < self.band[1]

    def grow(self, x0: float, y0: float, x1: float, y1: float) -> None:
        e = self.extent
        e[0], e[1], e[2], e[3] = min(e[0], x0), min(e[1], y0), max(e[2], x1), max(e[3], y1)

    def box(self, frame: _Pose, size: tuple[float, float, float]) -> None:
        h = 0.5 * np.asarray(size)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        pts = frame.apply(corners)
        if not self.in_band(float(pts[:, 2].min()), float(pts[:, 2].max())):
            return
        self.grow(*pts[:, :2].min(0), *pts[:, :2].max(0))
        if _upright(frame):
            yaw = math.atan2(frame.rot[1, 0], frame.rot[0, 0])
            self.boxes.append(Box((float(frame.pos[0]), float(frame.pos[1])), (float(size[0]), float(size[1])), yaw))
        else:
            self.polygons.append(Polygon(_hull(pts[:, :2])))

    def cylinder(self, frame: _Pose, r: float, length: float) -> None:
        if _upright(frame):
            z = float(frame.pos[2])
            if not self.in_band(z - 0.5 * length, z + 0.5 * length):
                return
            cx, cy = float(frame.pos[0]), float(frame.pos[1])
            self.grow(cx - r, cy - r, cx + r, cy + r)
            self.circles.append(Circle((cx, cy), r))
            return
        a = np.linspace(0.0, 2 * math.pi, RIM_POINTS, endpoint=False)
        rim = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)
        pts = frame.apply(np.concatenate([rim + [0, 0, -0.5 * length], rim + [0, 0, 0.5 * length]]))
        if not self.in_band(float(pts[:, 2].min()), float(pts[:, 2].max())):
            return
        self.grow(*pts[:, :2].min(0), *pts[:, :2].max(0))
        self.polygons.append(Polygon(_hull(pts[:, :2])))

    def sphere(self, frame: _Pose, r: float) -> None:
        cx, cy, cz = (float(v) for v in frame.pos)
        lo, hi = self.band
        nearest = min(max(cz, lo), hi)  # the band's height closest to the centre: the widest section in the band
        if abs(nearest - cz) >= r:
            return
        rs = math.sqrt(r * r - (nearest - cz) ** 2)
        self.grow(cx - rs, cy - rs, cx + rs, cy + rs)
        self.circles.append(Circle((cx, cy), rs))


def _upright(frame: _Pose) -> bool:
    """Whether the frame's z axis is the world's (no roll or pitch)."""
    return bool(math.hypot(frame.rot[0, 2], frame.rot[1, 2]) < UPRIGHT_RAD and frame.rot[2, 2] > 0)


def _hull(pts: np.ndarray) -> tuple[tuple[float, float], ...]:
    """The convex hull of 2D points (counter-clockwise; Andrew's monotone chain)."""
    p = sorted({(round(float(x), 12), round(float(y), 12)) for x, y in pts})
    if len(p) < 3:
        raise MapError(f"a shape's outline from above has no area (points {p})")

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[tuple[float, float]] = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return tuple(lower[:-1] + upper[:-1])


def load_sdf_world(
    path: str | pathlib.Path, margin_m: float = 1.0, z_band_m: tuple[float, float] = DEFAULT_Z_BAND_M
) -> WorldMap:
    """The Gazebo world file ``path`` (``.world`` / ``.sdf``) as a map named after the file (:func:`sdf_world`)."""
    p = pathlib.Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise MapError(f"{p}: cannot read the world file ({e.strerror or e})") from None
    return sdf_world(data, p.stem, str(p), margin_m, z_band_m)


def sdf_world(
    data: bytes | str,
    name: str,
    where: str,
    margin_m: float = 1.0,
    z_band_m: tuple[float, float] = DEFAULT_Z_BAND_M,
) -> WorldMap:
    """The SDF text ``data`` as the map ``name`` (see the module docstring): its first ``<world>``'s collision
    shapes, bounds ``margin_m`` beyond them. Text that is not SDF, or geometry that is not read, raises
    :class:`~hybridnav.world.maps.MapError` naming ``where`` (the file) and the model."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise MapError(f"{where}: not a readable XML file ({e})") from None
    world = root if root.tag == "world" else root.find("world")
    if root.tag not in ("sdf", "world") or world is None:
        raise MapError(f"{where}: no <world> in an <sdf> root; is it a Gazebo world file?")
    state = world.find("state")
    states = {m.get("name", ""): m for m in state.findall("model")} if state is not None else {}
    reader = _Reader(where, z_band_m)
    for m in world.findall("model"):
        reader.model(m, IDENTITY, "", states.get(m.get("name", "")))
    for inc in world.findall("include"):
        uri = (inc.findtext("uri") or "?").strip()
        raise reader.fail("world", f"<include> of {uri!r} needs Gazebo's model database; put the model in the file")
    x0, y0, x1, y1 = reader.extent
    if not math.isfinite(x0):
        raise MapError(f"{where}: the world has no obstacles between {z_band_m[0]} and {z_band_m[1]} m above the floor")
    return WorldMap(
        name=name,
        bounds=(x0 - margin_m, y0 - margin_m, x1 + margin_m, y1 + margin_m),
        boxes=tuple(reader.boxes),
        circles=tuple(reader.circles),
        polygons=tuple(reader.polygons),
        description=f"Gazebo world {name}: {len(reader.circles)} cylinders and spheres, {len(reader.boxes)} "
        f"boxes, {len(reader.polygons)} tilted shapes",
    )
