"""Figures over a map (map frame, metres): one helper draws the map, the plotters draw on it."""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from hybridnav.io import atomic_path
from hybridnav.world.maps import WorldMap


def map_axes(world: WorldMap, size_in: float = 6.0, title: str | None = None) -> tuple[Any, Any]:
    """A matplotlib figure and axes with ``world``'s static map drawn in the map frame (x, y in m)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.envs.render import MapRaster

    raster = MapRaster(world)
    fig, ax = plt.subplots(figsize=(size_in, size_in), dpi=110)
    ax.imshow(np.asarray(raster.background), extent=raster.extent)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title, fontsize=9)
    return fig, ax


def save_figure(fig: Any, path: str | pathlib.Path) -> None:
    """Write ``fig`` as PNG (laid out tightly) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def plot_outcomes(world: WorldMap, records: Sequence[Any], path: str | pathlib.Path, title: str) -> None:
    """Episodes' trajectories over the map, coloured by outcome (``records``: ``EpisodeRecord`` with trajectories)."""
    fig, ax = map_axes(world, title=f"{title} (green: reached, red: collision, orange: timeout)")
    for rec in records:
        t = np.array(rec.trajectory)
        color = "tab:green" if rec.success else ("tab:red" if rec.collision else "tab:orange")
        ax.plot(t[:, 0], t[:, 1], "-", color=color, lw=1.5)
        ax.plot(t[0, 0], t[0, 1], "o", color="k", ms=3)
        ax.plot(rec.goal[0], rec.goal[1], "s", color="tab:red", ms=5)
    save_figure(fig, path)


def plot_methods(world: WorldMap, records: dict[str, Any], path: str | pathlib.Path, title: str) -> None:
    """One episode of each method over the map (``records``: label -> ``EpisodeRecord`` with a trajectory)."""
    fig, ax = map_axes(world, title=title)
    for label, rec in records.items():
        t = np.array(rec.trajectory)
        end = "reached" if rec.success else ("collision" if rec.collision else "timeout")
        ax.plot(t[:, 0], t[:, 1], "-", lw=1.6, label=f"{label} ({end})")
    rec0 = next(iter(records.values()))
    ax.plot(rec0.start[0], rec0.start[1], "o", color="k", ms=5)
    ax.plot(rec0.goal[0], rec0.goal[1], "s", color="tab:red", ms=7)
    ax.legend(fontsize=7)
    save_figure(fig, path)


def plot_modes(
    world: WorldMap,
    traj: np.ndarray,
    goal: np.ndarray,
    path: str | pathlib.Path,
    modes: Sequence[str] | None = None,
    title: str | None = None,
) -> None:
    """One trajectory (T, >= 2) over the map; with ``modes`` (one per step) its points coloured by who drove."""
    fig, ax = map_axes(world, size_in=5.0, title=title or world.name)
    if modes:
        kinds = [m.split(":")[0] for m in modes]
        colours = {"classical": "tab:blue", "policy": "tab:orange"}
        for kind, colour in colours.items():
            seg = np.array([kk == kind for kk in kinds])
            pts = np.where(seg[:, None], traj[1:, :2], np.nan)
            ax.plot(pts[:, 0], pts[:, 1], ".", color=colour, ms=3, label=f"{kind} drives")
    else:
        ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:orange", lw=2, label="robot")
    ax.plot(traj[0, 0], traj[0, 1], "o", color="k", label="start")
    ax.plot(goal[0], goal[1], "s", color="tab:red", ms=8, label="target")
    ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path)


def plot_plan(world: WorldMap, cm: Any, pts: np.ndarray, path: str) -> None:
    """``world``'s costmap ``cm`` (free cells clear) and the path ``pts`` (n, 2; map frame, m) into the PNG ``path``."""

    fig, ax = map_axes(world, title=f"{world.name}: costmap and path")
    h, w = cm.shape
    x0, y0 = cm.origin
    ext = (x0, x0 + w * cm.resolution, y0, y0 + h * cm.resolution)
    shown = np.where(cm.cost == 0, np.nan, cm.cost.astype(float))  # the inflation over the map, free cells clear
    ax.imshow(shown, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=254, alpha=0.6)
    ax.plot(pts[:, 0], pts[:, 1], "-", color="tab:blue", lw=2, label="A* path")
    ax.plot(pts[0, 0], pts[0, 1], "o", color="tab:green", label="start")
    ax.plot(pts[-1, 0], pts[-1, 1], "*", color="tab:red", ms=12, label="goal")
    ax.legend(fontsize=8)
    save_figure(fig, path)
