"""The BARN worlds as shipped: ``worlds/world_N.world`` (Gazebo SDF) and ``paths/path_N.npy`` (the dataset's A*
path across the field, (row, column) cells), in a ``.tar.xz`` or a folder; and which of them a run takes.

A world becomes a map (:func:`hybridnav.world.sdf.sdf_world`) whose bounds reach past the start and the goal: the
field is open ground beyond its cylinders, as in Gazebo. It is read when first used (a worker reads the worlds it
runs; a malformed one is a :class:`~hybridnav.world.maps.MapError` naming the file then)."""

from __future__ import annotations

import dataclasses
import functools
import io
import pathlib
import re
import tarfile
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.experiments.barn.protocol import GOAL, START, TEST_WORLDS, optimal_time_s
from hybridnav.world.maps import WorldMap

#: the BARN dataset's world indices
ALL_WORLDS = range(300)
#: open ground kept around the start, the goal and the field (m)
GROUND_MARGIN_M = 3.0
#: half the side of the square around the start the simulator spawns in (m; the runs start at START)
SPAWN_HALF_M = 1.5

_WORLD_RE = re.compile(r"(?:^|/)worlds/world_(\d+)\.world$")
_PATH_RE = re.compile(r"(?:^|/)paths/path_(\d+)\.npy$")


@dataclass(frozen=True)
class BarnWorld:
    """One BARN world: its index (difficulty grows with it), the dataset's path cells, its SDF text and where it
    came from; the map is read from the text when first asked for."""

    index: int
    path_cells: np.ndarray
    sdf: bytes = dataclasses.field(repr=False)
    where: str = ""

    @functools.cached_property
    def world(self) -> WorldMap:
        """The world as a map, with open ground around (:func:`with_open_ground`)."""
        from hybridnav.world.sdf import sdf_world

        return with_open_ground(sdf_world(self.sdf, f"world_{self.index}", self.where))

    @property
    def optimal_time_s(self) -> float:
        return optimal_time_s(self.path_cells)


def parse_selection(spec: str) -> tuple[int, ...] | None:
    """World indices from ``--select``: ``all`` (None: every world the source holds), ``test`` (0, 6, ..., 294),
    a list ``0,6,12``, a range ``0-49`` (both ends included) or a slice ``0:300:6``, or lists of those."""
    spec = spec.strip()
    if spec == "all":
        return None
    if spec == "test":
        return TEST_WORLDS
    out: list[int] = []
    for part in spec.split(","):
        part = part.strip()
        try:
            if ":" in part:
                bits = [int(b) if b else None for b in part.split(":")]
                if len(bits) > 3:
                    raise ValueError
                out.extend(range(300)[slice(*bits)])
            elif "-" in part[1:]:
                lo, hi = part.split("-", 1)
                out.extend(range(int(lo), int(hi) + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise ConfigError(
                f"--select: {part!r} is not a world index, range (0-49) or slice (0:300:6); or use all / test"
            ) from None
    bad = [i for i in out if i not in ALL_WORLDS]
    if bad:
        raise ConfigError(f"--select: world indices run 0..299, got {bad[:5]}")
    return tuple(dict.fromkeys(out))


def _read_source(path: pathlib.Path, wanted: tuple[int, ...] | None) -> tuple[dict[int, bytes], dict[int, bytes]]:
    """The world files' and path files' bytes by index, from a ``.tar.xz`` or a folder."""
    worlds: dict[int, bytes] = {}
    paths: dict[int, bytes] = {}

    def keep(name: str, data_of: Callable[[], bytes]) -> None:
        for rx, into in ((_WORLD_RE, worlds), (_PATH_RE, paths)):
            m = rx.search(name)
            if m and (wanted is None or int(m.group(1)) in wanted):
                into[int(m.group(1))] = data_of()

    if path.is_dir():
        for f in sorted(path.rglob("*")):
            if f.is_file():
                keep(f.relative_to(path).as_posix(), f.read_bytes)
    elif path.is_file():
        try:
            with tarfile.open(path, "r:*") as tar:
                for member in tar:
                    if member.isfile():
                        fh = tar.extractfile(member)
                        if fh is not None:
                            keep(member.name, fh.read)
        except (tarfile.TarError, OSError, EOFError) as e:
            raise ConfigError(f"--worlds {path}: not a readable tar archive ({e})") from None
    else:
        raise ConfigError(f"--worlds {path}: no such file or folder (give the BARN .tar.xz or a folder with worlds/)")
    return worlds, paths


def with_open_ground(world: WorldMap) -> WorldMap:
    """``world`` with bounds that hold the start, the goal and :data:`GROUND_MARGIN_M` of open ground around, and
    the spawn region the pen around the start (:data:`SPAWN_HALF_M`): every BARN run starts and ends where the
    protocol says, so the simulator's random spawn is never used, and finding the free cells of a 3 m square takes
    a few ms where the whole area took 0.3 s, most of building an env."""
    x0, y0, x1, y1 = world.bounds
    xs = (x0, x1, START[0], GOAL[0])
    ys = (y0, y1, START[1], GOAL[1])
    m, h = GROUND_MARGIN_M, SPAWN_HALF_M
    return dataclasses.replace(
        world,
        bounds=(min(xs) - m, min(ys) - m, max(xs) + m, max(ys) + m),
        spawn_region=(START[0] - h, START[1] - h, START[0] + h, START[1] + h),
    )


def load_worlds(path: str | pathlib.Path, selection: tuple[int, ...] | None) -> list[BarnWorld]:
    """The selected BARN worlds of ``path`` (a ``.tar.xz`` as shipped or a folder with ``worlds/`` and
    ``paths/``), by index; a selected index the source lacks is a :class:`ConfigError` that says which."""
    src = pathlib.Path(path)
    worlds, paths = _read_source(src, selection)
    if not worlds:
        raise ConfigError(f"--worlds {src}: no worlds/world_N.world files in it")
    wanted = sorted(worlds) if selection is None else list(selection)
    missing = [i for i in wanted if i not in worlds or i not in paths]
    if missing:
        raise ConfigError(
            f"--worlds {src}: worlds {missing[:8]}{' ...' if len(missing) > 8 else ''} are not in it (a world needs "
            "worlds/world_N.world and paths/path_N.npy); select others"
        )
    out = []
    for i in wanted:
        try:
            cells = np.load(io.BytesIO(paths[i]), allow_pickle=False)
        except ValueError as e:
            raise ConfigError(f"--worlds {src}: paths/path_{i}.npy is not a numeric array ({e})") from None
        if cells.ndim != 2 or cells.shape[1] != 2 or not np.issubdtype(cells.dtype, np.number):
            raise ConfigError(f"--worlds {src}: paths/path_{i}.npy must be (K, 2) cells, got shape {cells.shape}")
        out.append(BarnWorld(i, np.asarray(cells, dtype=np.int64), worlds[i], f"{src}:worlds/world_{i}.world"))
    return out
