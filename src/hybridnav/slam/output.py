"""A SLAM result on disk: the occupancy grid by log-odds ray casting, ``map.yaml`` + ``map.pgm`` (ROS map_server),
``poses.txt``, ``map.png`` (the map, the trajectory, the loop closures), ``slam.json`` and the graph files a later
run continues from. Every file is written atomically."""

from __future__ import annotations

import io
import json
import pathlib
from dataclasses import asdict
from typing import Any

import numpy as np

from hybridnav.io import atomic_write_bytes, atomic_write_text
from hybridnav.slam.config import SlamConfig, SlamResult
from hybridnav.slam.live_render import FREE_THRESH, OCCUPIED_THRESH, GridMap, LiveRender
from hybridnav.slam.mapper import Mapper

#: the PGM values map_server (trinary, negate 0) reads as occupied, free and unknown
PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205


def render(
    poses: list[np.ndarray], points: list[np.ndarray], cfg: SlamConfig, free: list[np.ndarray] | None = None
) -> GridMap:
    """Cast every scan's returns (base frame) from its pose (map frame) into a log-odds grid (``cfg``: its cell
    size and the probabilities of a hit and a miss). ``free``: per scan, the ends (base frame) of the rays that
    returned nothing, cast as misses alone (Cartographer's missing-data rays: nothing stood within range). The
    casts are :class:`~hybridnav.slam.live_render.LiveRender`'s, from an empty grid."""
    return LiveRender(cfg).render(np.asarray(poses, np.float64).reshape(-1, 3), points, free)


def pgm_bytes(grid: GridMap) -> bytes:
    """The trinary PGM (P5) map_server reads: row 0 of the file is the map's top."""
    img = np.full(grid.probability.shape, PGM_UNKNOWN, np.uint8)
    img[grid.free()] = PGM_FREE
    img[grid.occupied()] = PGM_OCCUPIED
    img = np.ascontiguousarray(img[::-1])
    h, w = grid.probability.shape[0], grid.probability.shape[1]
    return f"P5\n{w} {h}\n255\n".encode() + img.tobytes()


def map_yaml(grid: GridMap, image: str = "map.pgm") -> str:
    return (
        f"image: {image}\nmode: trinary\nresolution: {grid.resolution}\n"
        f"origin: [{grid.origin[0]:.6f}, {grid.origin[1]:.6f}, 0.0]\nnegate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\n"
    )


def png_bytes(grid: GridMap, result: SlamResult, title: str = "") -> bytes:
    """The map with the trajectory (every scan's pose) and the loop closures (keyframe pairs) drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = np.full(grid.probability.shape, 0.8)
    img[grid.free()] = 1.0
    img[grid.occupied()] = 0.0
    h, w = (int(v) for v in np.shape(img))
    ox, oy = grid.origin
    extent = (ox, ox + w * grid.resolution, oy, oy + h * grid.resolution)
    scale = max(w, h) / 1000.0
    fig, ax = plt.subplots(
        figsize=(max(4.0, 8 * w / max(w, h) * max(1.0, scale)), max(4.0, 8 * h / max(w, h) * max(1.0, scale)))
    )
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    p = result.scan_poses
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:blue", lw=0.6, label="trajectory")
    for c in result.loops:
        a, b = result.poses[c.i], result.poses[c.j]
        ax.plot([a[0], b[0]], [a[1], b[1]], "-", color="tab:red", lw=0.8, alpha=0.7)
    if result.loops:
        ax.plot([], [], "-", color="tab:red", label=f"loop closures ({len(result.loops)})")
    left_out = [r for r in result.loop_records if r.status != "kept"]
    for r in left_out:  # the loop closures the graph disagreed with: where the map is doubtful
        if max(r.i, r.j) < len(result.poses):
            a, b = result.poses[r.i], result.poses[r.j]
            ax.plot([a[0], b[0]], [a[1], b[1]], ":", color="tab:orange", lw=1.5)
            ax.plot([b[0]], [b[1]], "x", color="tab:orange", ms=9, mew=2)
    if left_out:
        ax.plot([], [], "x:", color="tab:orange", label=f"loop closures left out, the map doubtful ({len(left_out)})")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{result.stats.get('scans_used', 0)} scans, {len(result.keyframes)} keyframes")
    ax.legend(loc="best", fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def poses_text(result: SlamResult) -> str:
    return "".join(
        f"{t:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}\n" for t, p in zip(result.scan_times, result.scan_poses, strict=True)
    )


def write_result(
    result: SlamResult, out: str | pathlib.Path, grid: GridMap | None = None, extra: dict[str, Any] | None = None
) -> GridMap:
    """Everything in ``out`` (made if missing): map.yaml, map.pgm, poses.txt, map.png, slam.json, graph.json and
    graph.npz. Returns the grid."""
    from hybridnav.slam.store import graph_arrays, graph_json

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if grid is None:
        import time

        t0 = time.perf_counter()
        grid = render_result(result)
        result.stats.setdefault("timing_s", {})["map_s"] = time.perf_counter() - t0
    atomic_write_bytes(out / "map.pgm", pgm_bytes(grid))
    atomic_write_text(out / "map.yaml", map_yaml(grid))
    atomic_write_text(out / "poses.txt", poses_text(result))
    arrays = graph_arrays(result)
    from hybridnav.io import atomic_savez

    atomic_savez(out / "graph.npz", **arrays)
    atomic_write_text(out / "graph.json", json.dumps(graph_json(result), indent=1))
    atomic_write_bytes(out / "map.png", png_bytes(grid, result))
    h, w = grid.probability.shape
    stats = dict(result.stats) | {
        "map": {"width": w, "height": h, "resolution_m": grid.resolution, "origin": list(grid.origin)},
        "config": asdict(result.config),
    }
    atomic_write_text(out / "slam.json", json.dumps(stats | (extra or {}), indent=1))
    return grid


def live_grid(mapper: Mapper, scan_free: list[np.ndarray] | None = None, live: LiveRender | None = None) -> GridMap:
    """The map so far of a mapper still adding scans: its keyframes' returns from their current poses (and, with
    ``scan_free``, every scan's no-return rays by scan index, those of the keyframes' scans as free space); cast
    by ``live`` (kept from call to call: incrementally), or from scratch."""
    free = [scan_free[kf.scan] for kf in mapper.keyframes] if scan_free is not None else None
    points = [kf.points for kf in mapper.keyframes]
    if live is None:
        return render(list(mapper.poses), points, mapper.cfg, free)
    return live.render(np.asarray(mapper.poses, np.float64).reshape(-1, 3), points, free)


def render_result(result: SlamResult) -> GridMap:
    """The map of a result: the scans of its last drive from their poses, and the keyframes of earlier drives."""
    last = max((kf.drive for kf in result.keyframes), default=0)
    poses = [result.poses[k] for k, kf in enumerate(result.keyframes) if kf.drive != last]
    points = [kf.points for kf in result.keyframes if kf.drive != last]
    free = None
    if result.scan_free is not None:
        free = [np.zeros((0, 2)) for _ in points] + result.scan_free
    return render(poses + list(result.scan_poses), points + result.scan_points, result.config, free)
