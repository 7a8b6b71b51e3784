"""The graph files of a map (``graph.json``: the settings, keyframes and constraints; ``graph.npz``: the
keyframes' returns, no pickles), and the :class:`~hybridnav.slam.mapper.Mapper` that continues a map from them."""

from __future__ import annotations

import json
import pathlib
from dataclasses import asdict, fields
from typing import Any

import numpy as np

from hybridnav.slam.config import Keyframe, SlamConfig, SlamResult
from hybridnav.slam.graph import Constraint, PoseGraph, triple
from hybridnav.slam.logs import SlamInputError
from hybridnav.slam.mapper import Mapper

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
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            got = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise SlamInputError(f"{gj}: format {got!r}, expected {FORMAT!r}")
        names = {f.name for f in fields(SlamConfig)}
        cfg = config or SlamConfig(**{k: v for k, v in dict(data["config"]).items() if k in names})
        kfs = [_keyframe(k) for k in data["keyframes"]]
        cons = [Constraint.from_json(c) for c in data["constraints"]]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as e:
        raise SlamInputError(f"{gj}: malformed graph file ({type(e).__name__}: {e})") from None
    arrays = read_npz(folder / "graph.npz", "SLAM graph points", SlamInputError)
    try:
        pts = np.asarray(arrays["points"], np.float64).reshape(-1, 2)
        offsets = np.asarray(arrays["offsets"], np.int64).reshape(-1)
    except (KeyError, ValueError, TypeError) as e:
        raise SlamInputError(f"{folder / 'graph.npz'}: malformed ({e})") from None
    n = len(kfs)
    if offsets.shape != (n + 1,) or offsets[0] != 0 or offsets[-1] != pts.shape[0] or np.any(np.diff(offsets) < 0):
        raise SlamInputError(f"{folder / 'graph.npz'}: its points do not match graph.json's {n} keyframes")
    if not np.isfinite(pts).all():
        raise SlamInputError(f"{folder / 'graph.npz'}: a point is not finite")
    bad = [c for c in cons if not (0 <= c.j < n and (c.kind == "prior" or (0 <= c.i < n and c.i != c.j)))]
    if bad or not any(c.kind == "prior" for c in cons):
        raise SlamInputError(f"{gj}: a constraint names a missing keyframe, or no prior holds the graph")
    m = Mapper(cfg, PoseGraph())
    for k, (scan, t, odom, pose, drive) in enumerate(kfs):
        m.graph.add_node(pose)
        m.keyframes.append(Keyframe(scan, t, odom, pts[offsets[k] : offsets[k + 1]], drive))
        m.adjacency.append(set())
    for c in cons:
        m.graph.add(c)
        if c.kind != "prior":
            m.adjacency[c.i].add(c.j)
            m.adjacency[c.j].add(c.i)
    try:
        m.graph.update()
        m.poses = m.graph.poses()
    except RuntimeError as e:  # gtsam: an indeterminate system (keyframes no constraint reaches)
        raise SlamInputError(f"{gj}: the graph cannot be solved ({e})") from None
    if not np.isfinite(m.poses).all():
        raise SlamInputError(f"{gj}: the graph's solution is not finite")
    return m


def _keyframe(k: Any) -> tuple[int, float, np.ndarray, np.ndarray, int]:
    """(scan, t, odometry, pose, drive) of a keyframe's JSON, checked."""
    odom = np.array(triple(k["odom"], "keyframe odom"))
    pose = np.array(triple(k["pose"], "keyframe pose"))
    t = float(k["t"])
    if not np.isfinite(t):
        raise ValueError(f"keyframe stamp {t} is not finite")
    return int(k["scan"]), t, odom, pose, int(k.get("drive", 0))
