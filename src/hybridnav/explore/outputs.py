"""What an exploration writes: the map (map.yaml, map.pgm, the graph), explore.json, the GIF of the run, the built map
against the world (PNG), and its progress lines."""

from __future__ import annotations

import math
import pathlib
from typing import Any

import numpy as np

from hybridnav.explore.config import ExploreResult
from hybridnav.geometry import compose_all


def write_explore(res: ExploreResult, out: str | pathlib.Path, session: bool = True) -> pathlib.Path:
    """``out``: the map as ``slam build`` writes it (map.yaml, map.pgm, map.png, poses.txt, slam.json, graph),
    ``explore.json``, ``explore.gif`` (the map growing, the robot, the frontiers), ``explore.png`` (the built map
    beside the world) and, with ``session``, the recorded session as a rosbag2 folder ``session`` (/scan, /odom,
    /tf, and the true pose on /hybridnav_sim/status). Every file is written atomically."""
    import json

    from hybridnav.explore.drive import SimulatedDrive, write_drive_bag
    from hybridnav.io import atomic_write_text
    from hybridnav.slam.output import write_result

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_result(res.slam, out, extra={"explore": "explore.json"})
    if session:
        write_drive_bag(SimulatedDrive(res.drive, res.truth, res.record["map"], res.record["robot"], 0.0, False),
                        out / "session")  # fmt: skip
    write_gif(res, out / "explore.gif")
    write_comparison(res, out / "explore.png")
    atomic_write_text(out / "explore.json", json.dumps(res.record, indent=1))
    return out


def write_gif(res: ExploreResult, path: pathlib.Path, max_side: int = 480) -> None:
    """The frames on one canvas (the union of their maps' extents), the map growing with the trajectory (red),
    the frontiers (blue) and the goal (green)."""
    import imageio.v2 as imageio
    from PIL import Image, ImageDraw

    from hybridnav.io import atomic_path

    if not res.frames:
        return
    r = 0.05
    x0 = min(f.origin[0] for f in res.frames)
    y0 = min(f.origin[1] for f in res.frames)
    x1 = max(f.origin[0] + f.classes.shape[1] * r for f in res.frames)
    y1 = max(f.origin[1] + f.classes.shape[0] * r for f in res.frames)
    w, h = int(math.ceil((x1 - x0) / r)), int(math.ceil((y1 - y0) / r))
    scale = max(1, int(max_side // max(w, h)))
    colours = np.array([[255, 255, 255], [0, 0, 0], [205, 205, 205]], np.uint8)
    images: list[Any] = []
    for f in res.frames:
        canvas = np.full((h, w, 3), 205, np.uint8)
        j0 = int(round((f.origin[0] - x0) / r))
        i0 = int(round((f.origin[1] - y0) / r))
        fh, fw = f.classes.shape
        canvas[i0 : i0 + fh, j0 : j0 + fw] = colours[f.classes]
        img = Image.fromarray(np.ascontiguousarray(canvas[::-1]))
        img = img.resize((w * scale, h * scale), Image.Resampling.NEAREST)
        d = ImageDraw.Draw(img)

        def px(x: float, y: float) -> tuple[float, float]:
            return ((x - x0) / r * scale, (h - (y - y0) / r) * scale)

        for fx, fy in f.frontier_xy:
            cx, cy = px(fx, fy)
            d.rectangle((cx - scale / 2, cy - scale / 2, cx + scale / 2, cy + scale / 2), fill=(30, 100, 255))
        if len(f.trajectory) > 1:
            step = max(1, len(f.trajectory) // 2000)
            d.line([px(x, y) for x, y in f.trajectory[::step]], fill=(220, 30, 30), width=2)
        rx, ry = px(*f.trajectory[-1])
        d.ellipse((rx - 4, ry - 4, rx + 4, ry + 4), fill=(220, 30, 30))
        if f.goal is not None:
            gx, gy = px(*f.goal)
            d.ellipse((gx - 4, gy - 4, gx + 4, gy + 4), outline=(0, 170, 0), width=2)
        d.text((4, 4), f"t = {f.t:5.0f} s", fill=(0, 0, 0))
        images.append(np.asarray(img))
    with atomic_path(path) as tmp:
        imageio.mimsave(tmp, images, duration=0.25, loop=0)


def write_comparison(res: ExploreResult, path: pathlib.Path) -> None:
    """The written map (in the world frame, by the start pose) beside the world's own map."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.explore.score import surface_cells
    from hybridnav.io import atomic_write_bytes
    from hybridnav.slam.output import render_result

    grid = render_result(res.slam)
    surf, origin = surface_cells(_world_of(res.record["map"]), grid.resolution)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.5))
    img = np.full(grid.probability.shape, 0.8)
    img[grid.free()] = 1.0
    img[grid.occupied()] = 0.0
    s = res.start
    h, w = grid.probability.shape
    # the built map drawn in the world frame: its image rotated by the start yaw about the map origin
    from matplotlib.transforms import Affine2D

    ax = axes[0]
    tr = Affine2D().rotate(float(s[2])).translate(float(s[0]), float(s[1])) + ax.transData
    ox, oy = grid.origin
    im = ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", interpolation="nearest",
                   extent=(ox, ox + w * grid.resolution, oy, oy + h * grid.resolution))  # fmt: skip
    im.set_transform(tr)
    p = compose_all(s, res.slam.scan_poses)
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:red", lw=0.6)
    rec = res.record
    ax.set_title(f"built: {100 * rec['mapped_share']:.1f} % of the free area, ATE {rec['ate_m']:.3f} m")
    sh, sw = surf.shape
    ext = (origin[0], origin[0] + sw * grid.resolution, origin[1], origin[1] + sh * grid.resolution)
    axes[1].imshow(np.where(surf, 0.0, 1.0), cmap="gray", vmin=0, vmax=1, origin="lower", extent=ext)
    shown = pathlib.Path(rec["map"]).name if str(rec["map"]).endswith((".yaml", ".yml")) else rec["map"]
    axes[1].set_title(f"the world: {shown}")
    for a in axes:
        a.set_xlim(ext[0] - 0.5, ext[1] + 0.5)
        a.set_ylim(ext[2] - 0.5, ext[3] + 0.5)
        a.set_aspect("equal")
        a.set_xlabel("x (m, world)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _world_of(name: str) -> Any:
    from hybridnav.world.registry import load_map

    return load_map(name)


def print_explore_progress(p: dict[str, Any]) -> None:
    """The progress line on stderr: simulated time, the share mapped (against the world's free area), keyframes,
    frontiers, the simulation's speed and the most the rest can take (to the time limit; it ends earlier when the
    frontiers run out)."""
    import sys

    if "stage" in p:
        print(f"\r  explore: {p['stage']}   ", end="", file=sys.stderr, flush=True)
        return
    rate = p["t"] / max(p["wall_s"], 1e-9)
    eta = (p["limit_s"] - p["t"]) / max(rate, 1e-9)
    print(
        f"\r  explore: t {p['t']:.0f} s, {100 * p['mapped_share']:.1f} % mapped, {p['keyframes']} keyframes, "
        f"{p['frontiers']} frontiers, {rate:.0f}x real time, ETA <= {eta:.0f} s   ",
        end="",
        file=sys.stderr,
        flush=True,
    )
