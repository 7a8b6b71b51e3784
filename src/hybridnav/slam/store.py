"""The graph files of a map (``graph.json``: the settings, keyframes and constraints; ``graph.npz``: the
keyframes' returns, no pickles), and the :class:`~hybridnav.slam.mapper.Mapper` that continues a map from them."""

from __future__ import annotations

import json
import pathlib
from dataclasses import asdict, fields
from typing import Any

import numpy as np

from hybridnav.slam.graph import Constraint, PoseGraph
from hybridnav.slam.logs import SlamInputError
from hybridnav.slam.mapper import Keyframe, Mapper, SlamConfig, SlamResult

FORMAT = "hybridnav-slam-graph/1"


def graph_json(result: SlamResult) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "config": asdict(result.config),
        "keyframes": [
            {
                "scan": kf.scan,
                "t": kf.t,
                "odom": [float(v) for v in kf.odom],
                "pose": [float(v) for v in p],
                "drive": kf.drive,
            }
            for kf, p in zip(result.keyframes, result.poses, strict=True)
        ],
        "constraints": [c.to_json() for c in result.constraints],
    }


def graph_arrays(result: SlamResult) -> dict[str, np.ndarray]:
    counts = np.array([kf.points.shape[0] for kf in result.keyframes], np.int64)
    pts = np.concatenate([kf.points for kf in result.keyframes]) if result.keyframes else np.zeros((0, 2))
    return {"points": pts.astype(np.float32), "offsets": np.concatenate(([0], np.cumsum(counts)))}


def load_mapper(folder: str | pathlib.Path, config: SlamConfig | None = None) -> Mapper:
    """A mapper holding the map in ``folder`` (its graph files), ready for the next drive; its settings are the
    map's own unless ``config`` is given."""
    from hybridnav.io import read_npz

    folder = pathlib.Path(folder)
    gj = folder / "graph.json"
    if not gj.is_file():
        raise SlamInputError(f"{folder}: no graph.json (a folder written by `hybridnav slam build` holds one)")
    try:
        data = json.loads(gj.read_text())
        if data.get("format") != FORMAT:
            raise SlamInputError(f"{gj}: format {data.get('format')!r}, expected {FORMAT!r}")
        names = {f.name for f in fields(SlamConfig)}
        cfg = config or SlamConfig(**{k: v for k, v in data["config"].items() if k in names})
        kfs_j = data["keyframes"]
        cons = [Constraint.from_json(c) for c in data["constraints"]]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise SlamInputError(f"{gj}: malformed graph file ({e})") from None
    arrays = read_npz(folder / "graph.npz", "SLAM graph points", SlamInputError)
    pts, offsets = np.asarray(arrays["points"], np.float64), np.asarray(arrays["offsets"], np.int64)
    if offsets.shape != (len(kfs_j) + 1,) or offsets[-1] != pts.shape[0] or np.any(np.diff(offsets) < 0):
        raise SlamInputError(f"{folder / 'graph.npz'}: its points do not match graph.json's {len(kfs_j)} keyframes")
    m = Mapper(cfg, PoseGraph())
    poses = np.array([k["pose"] for k in kfs_j], float).reshape(-1, 3)
    if not np.isfinite(poses).all() or any(c.i >= len(kfs_j) or c.j >= len(kfs_j) for c in cons):
        raise SlamInputError(f"{gj}: a pose is not finite or a constraint names a missing keyframe")
    for k, kj in enumerate(kfs_j):
        m.graph.add_node(poses[k])
        m.keyframes.append(
            Keyframe(
                int(kj["scan"]),
                float(kj["t"]),
                np.asarray(kj["odom"], float),
                pts[offsets[k] : offsets[k + 1]],
                int(kj.get("drive", 0)),
            )
        )
        m.adjacency.append(set())
    for c in cons:
        m.graph.add(c)
        if c.kind != "prior":
            m.adjacency[c.i].add(c.j)
            m.adjacency[c.j].add(c.i)
    m.graph.update()
    m.poses = m.graph.poses()
    return m
