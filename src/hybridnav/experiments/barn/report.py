"""What a BARN evaluation writes: ``barn.json`` (``summary`` and ``runs``), ``barn.csv``, ``barn.md``,
``score_by_world.png`` (each world's mean score against its index, which follows difficulty) and ``hardest.png``
(the five worlds of lowest mean score, every run's path drawn on them). Every file is written atomically."""

from __future__ import annotations

import csv
import json
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from hybridnav.experiments.barn.protocol import GOAL, START, path_to_world
from hybridnav.experiments.barn.run import BarnRecord
from hybridnav.experiments.barn.worlds import BarnWorld
from hybridnav.io import atomic_open, atomic_write_text

#: published figures the table stands beside (Gazebo; SOURCE.md of the benchmark's data)
PUBLISHED = (
    ("move_base + DWA, the challenge's baseline (Gazebo, 50 test worlds x 10)", 0.1693, 0.880, 0.048, 0.072, 33.5),
    ("best reported entry, LiCS 2024 (Gazebo, hidden worlds)", 0.4762, None, None, None, None),
)


def _cell(v: float | None, fmt: str) -> str:
    return "" if v is None or not np.isfinite(v) else format(v, fmt)


def barn_table(summaries: Sequence[dict[str, Any]], published: bool = True) -> str:
    """A markdown table of BARN summaries: method, worlds x runs, score, success, collision, timeout, mean time of
    the successful runs, CPU minutes; the published figures below them."""
    head = "| method | worlds x runs | score | success | collision | timeout | time (s) | wall (min) |\n"
    head += "|---|---|---|---|---|---|---|---|\n"
    rows = [
        f"| {s['method']} | {s['worlds']} x {s['runs_per_world']} | {_cell(s['score'], '.4f')} | "
        f"{_cell(s['success'], '.3f')} | {_cell(s['collision'], '.3f')} | {_cell(s['timeout'], '.3f')} | "
        f"{_cell(s['time_s'], '.1f')} | {_cell(s['wall_s'] / 60, '.1f')} |"
        for s in summaries
    ]
    if published:
        rows += [
            f"| {name} | | {_cell(sc, '.4f')} | {_cell(ok, '.3f')} | {_cell(col, '.3f')} | {_cell(to, '.3f')} | "
            f"{_cell(t, '.1f')} | |"
            for name, sc, ok, col, to, t in PUBLISHED
        ]
    return head + "\n".join(rows) + "\n"


def write_barn_outputs(
    out: str | pathlib.Path, summary: dict[str, Any], records: Sequence[BarnRecord], worlds: Sequence[BarnWorld]
) -> pathlib.Path:
    """Write the evaluation's files into ``out`` (see the module docstring); returns the JSON's path."""
    d = pathlib.Path(out)
    d.mkdir(parents=True, exist_ok=True)
    rows = [r.row() for r in records]
    path = d / "barn.json"
    atomic_write_text(path, json.dumps({"summary": summary, "runs": rows}, indent=1))
    with atomic_open(d / "barn.csv", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["world"])
        w.writeheader()
        w.writerows(rows)
    atomic_write_text(d / "barn.md", f"# BARN: {summary['method']}\n\n" + barn_table([summary]))
    _plot_scores(d / "score_by_world.png", summary, records)
    _plot_hardest(d / "hardest.png", records, worlds)
    return path


def world_scores(records: Sequence[BarnRecord]) -> dict[int, float]:
    """Each world's mean score over its runs."""
    by: dict[int, list[float]] = {}
    for r in records:
        by.setdefault(r.world, []).append(r.score)
    return {w: float(np.mean(v)) for w, v in sorted(by.items())}


def _plot_scores(path: pathlib.Path, summary: dict[str, Any], records: Sequence[BarnRecord]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.eval.plots import save_figure

    scores = world_scores(records)
    failed = {r.world for r in records if not r.success}
    fig, ax = plt.subplots(figsize=(9, 3.2))
    xs = np.array(list(scores))
    ys = np.array(list(scores.values()))
    ax.scatter(xs, ys, s=10, c=["tab:red" if w in failed else "tab:blue" for w in xs])
    ax.axhline(summary["score"], color="k", lw=0.8, ls="--", label=f"mean {summary['score']:.3f}")
    ax.set_xlabel("world index (difficulty grows with it)")
    ax.set_ylabel("mean score")
    ax.set_ylim(0, 0.52)
    ax.set_title(f"BARN: {summary['method']} (red: a failed run)")
    ax.legend(loc="lower left")
    save_figure(fig, path)


def _plot_hardest(path: pathlib.Path, records: Sequence[BarnRecord], worlds: Sequence[BarnWorld]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from hybridnav.eval.plots import save_figure

    scores = world_scores(records)
    hardest = sorted(scores, key=lambda w: (scores[w], -w))[:5]
    by_index = {w.index: w for w in worlds}
    fig, axes = plt.subplots(1, max(1, len(hardest)), figsize=(3.2 * max(1, len(hardest)), 5.5), squeeze=False)
    for ax, wi in zip(axes[0], hardest, strict=False):
        bw = by_index[wi]
        for c in bw.world.circles:
            ax.add_patch(Circle(c.center, c.radius, color="0.2"))
        ref = path_to_world(bw.path_cells)
        ax.plot(ref[:, 0], ref[:, 1], color="0.6", lw=1, ls=":")
        for r in records:
            if r.world == wi:
                colour = "tab:green" if r.success else "tab:red" if r.collided else "tab:orange"
                ax.plot(r.trajectory[:, 0], r.trajectory[:, 1], color=colour, lw=1)
        ax.plot(*START[:2], "ko", ms=4)
        ax.add_patch(Circle(GOAL, 1.0, fill=False, color="tab:green", ls="--"))
        ax.set_xlim(-5.5, 1.0)
        ax.set_ylim(1.0, 14.5)
        ax.set_aspect("equal")
        ax.set_title(f"world {wi}: {scores[wi]:.3f}", fontsize=9)
    fig.suptitle("the five hardest worlds (green: success, red: collision, orange: timeout)", fontsize=9)
    save_figure(fig, path)
