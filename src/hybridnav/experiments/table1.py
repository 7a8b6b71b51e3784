"""The paper's Table 1 as one command (``hybridnav benchmark``): five methods x maps on the same seeded episodes.

Every method runs the same start/target pairs (episode i of seed S is ``reset(seed=S + i)``); the two map-based
methods (``navigation``, ``hybrid``) localize with the noisy pose source, as the paper adds localization noise to
them. Written to ``out``: ``table1.md`` (average reward per episode, the paper's metric, beside the paper's own
numbers; then success, collision, timeout, time to goal, path length and SPL with 95 % intervals),
``results.json`` (the ``evaluate`` summaries) and ``results.csv``, ``bars.png`` (reward and success per map and
method) and ``trajectories_<map>.png`` (the first episode of every method over the map, like the paper's Fig. 23).
"""

from __future__ import annotations

import csv
import json
import pathlib
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from hybridnav.conditions import IDEAL, Conditions
from hybridnav.distributed import Backend
from hybridnav.eval.report import markdown_table
from hybridnav.eval.runner import EpisodeRecord, evaluate, shared_pool
from hybridnav.eval.spec import RunSpec
from hybridnav.explore.cache import with_built_map
from hybridnav.io import atomic_open, atomic_path, atomic_write_text

#: Table 1's columns, in the paper's order, and their names there
TABLE1_METHODS = ("sac", "navigation", "sac_bc", "bc", "hybrid")
PAPER_NAMES = {
    "sac": "SAC",
    "navigation": "Navigation",
    "sac_bc": "SAC with behavior cloning",
    "bc": "Behavior cloning",
    "hybrid": "Navigation with SAC (ours)",
    "dagger": "DAgger, memory (not in the paper)",
    "dagger_robust": "DAgger, memory, latency-trained (not in the paper)",
    "learned": "best learned (not in the paper)",
}
#: what ``hybridnav benchmark`` runs by default: Table 1's five and the best learned policy alone
DEFAULT_METHODS = (*TABLE1_METHODS, "dagger")
#: the paper's Table 1: average reward per episode (10 reaches per cell, Gazebo, its own reward weights)
PAPER_TABLE1 = {
    "map1": {"sac": 105, "navigation": 126, "sac_bc": 110, "bc": -9, "hybrid": 119},
    "map2": {"sac": 40, "navigation": 105, "sac_bc": 42, "bc": -53, "hybrid": 117},
    "map3": {"sac": 114, "navigation": 94, "sac_bc": 13, "bc": -12, "hybrid": 119},
}


def benchmark(
    out: str | pathlib.Path,
    maps: Sequence[str] = ("map1", "map2", "map3"),
    methods: Sequence[str] = TABLE1_METHODS,
    episodes: int = 200,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
    detectors: Sequence[str] | None = None,
    max_steps: int | None = None,
    conditions: Conditions = IDEAL,
    robot: str | None = None,
    any_robot: bool = False,
    backend: Backend | None = None,
) -> list[dict[str, Any]]:
    """Run every method on every map; write the files listed in the module docstring; return the summaries.

    ``detectors`` (``--detector`` names): the first is the one every camera method uses; each further one adds
    a ``hybrid [NAME]`` column (the hybrid with that detector), e.g. ``("threshold", "onnx")``. ``max_steps``:
    the episode limit in control steps (None: each map's, see :class:`~hybridnav.sim.config.TaskConfig`);
    ``conditions``: what the map-based methods are told of the target (:mod:`hybridnav.conditions`); ``robot``: a
    robot profile name or file (None: the default); ``any_robot``: let policies trained for another robot drive;
    ``backend``: where the episodes run (:class:`~hybridnav.distributed.Backend`, default local)."""
    from hybridnav.navigation.factory import method_spec

    if detectors is None:
        detectors = (conditions.detector or "threshold",)
    if not detectors:
        raise ValueError("benchmark needs at least one detector, e.g. ('threshold',)")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summaries: list[dict[str, Any]] = []
    firsts: dict[str, dict[str, EpisodeRecord]] = {}
    t0 = time.perf_counter()
    extra = [("hybrid", d) for d in detectors[1:]] if "hybrid" in methods else []
    cells = [(m, meth, det) for m in maps for meth, det in [(x, detectors[0]) for x in methods] + extra]
    columns = list(methods) + [column_name(meth, det) for meth, det in extra]
    with shared_pool(workers, backend) as pool:  # one set of worker processes for every cell
        for k, (m, meth, det) in enumerate(cells):
            col = meth if det == detectors[0] else column_name(meth, det)
            if progress:
                took = (time.perf_counter() - t0) / 60
                print(f"[{k + 1}/{len(cells)}] {col} on {m} ({took:.1f} min)", file=sys.stderr)
            reads = method_spec(meth).reads
            run = RunSpec.create(
                meth,
                m,
                episodes,
                seed,
                robot=robot,
                detector=det if "detector" in reads else None,  # the column's, also where the conditions name one
                any_robot=any_robot and "any_robot" in reads,
                conditions=with_built_map(conditions, m, robot, seed),
                max_steps=max_steps,
                backend=backend,
                workers=workers,
            )
            summary, records = evaluate(run, progress=progress, pool=pool)
            summary["column"] = col
            summary["detector"] = det
            summaries.append(summary)
            # as each cell finishes: an interrupted benchmark keeps the cells it has (results.json is complete again,
            # with the tables and plots, at the end)
            atomic_write_text(out / "results.json", json.dumps(summaries, indent=1))
            kept = [r for r in records if r.trajectory]
            if kept:
                firsts.setdefault(m, {})[col] = kept[0]
    atomic_write_text(out / "results.json", json.dumps(summaries, indent=1))
    _write_csv(summaries, out / "results.csv")
    atomic_write_text(out / "table1.md", table1_markdown(summaries, episodes, seed, conditions))  # names the robot
    _bars(summaries, maps, columns, out / "bars.png")
    for m, recs in firsts.items():
        _trajectories(m, recs, out / f"trajectories_{m}.png")
    return summaries


def describe_conditions(c: Conditions) -> str:
    """One line for a table: the conditions' name and what they set."""
    te = c.target_error
    parts = [
        f"target position {'exact' if not te.active else f'{te.kind} {te.size_m:g} m'}",
        f"pose {c.pose or 'noisy'}",
        f"latency {c.latency.sense_steps}+{c.latency.act_steps} periods"
        + (f" (+1 with p {c.latency.jitter_prob:g})" if c.latency.jitter_prob else ""),
    ]
    if c.acceleration is not None:
        parts.append(f"acceleration limits {c.acceleration[0]:g} m/s^2, {c.acceleration[1]:g} rad/s^2")
    if c.detector is not None:
        parts.append(f"detector {c.detector}")
    return f"`{c.name}` ({', '.join(parts)})"


def column_name(method: str, detector: str) -> str:
    """The Table 1 column of ``method`` run with a further detector, e.g. ``hybrid [onnx]``."""
    return f"{method} [{detector}]"


def _column(s: dict[str, Any]) -> str:
    return str(s.get("column", s["method"]))


def _title(column: str) -> str:
    base, _, det = column.partition(" [")
    return PAPER_NAMES.get(base, base) + (f" [{det}" if det else "")


def _robot_name(summary: dict[str, Any]) -> str:
    robot = summary.get("robot")
    return str(robot.get("name", "turtlebot3_burger")) if isinstance(robot, dict) else "turtlebot3_burger"


def table1_markdown(summaries: list[dict[str, Any]], episodes: int, seed: int, conditions: Conditions = IDEAL) -> str:
    by = {(s["map"], _column(s)): s for s in summaries}
    maps = list(dict.fromkeys(s["map"] for s in summaries))
    methods = [m for m in TABLE1_METHODS if any(_column(s) == m for s in summaries)]
    methods += [c for c in dict.fromkeys(_column(s) for s in summaries) if c not in TABLE1_METHODS]
    dets = sorted({str(s.get("detector", "threshold")) for s in summaries if s["method"] != "navigation"})
    lines = [
        f"# Table 1: average reward per episode ({episodes} episodes per cell, seed {seed}; paper in parentheses)",
        "",
        f"Target detector: {', '.join(dets)} (a further one adds a `hybrid [name]` column).",
        "",
        f"Conditions: {describe_conditions(conditions)}.",
        "",
        f"Robot: {', '.join(dict.fromkeys(_robot_name(s) for s in summaries))}.",
        "",
        "| map | " + " | ".join(_title(m) for m in methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for mp in maps:
        cells = []
        for meth in methods:
            s = by.get((mp, meth))
            paper = PAPER_TABLE1.get(mp, {}).get(meth.partition(" [")[0])
            ours = "-" if s is None else f"{s['mean_reward']:.1f}"
            cells.append(ours + (f" ({paper})" if paper is not None else ""))
        lines.append(f"| {mp} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The rewards are this project's (the paper's weights are not published; ours are in `RewardConfig`), so",
        "compare the ordering of the methods, not the values.",
        "",
        "## Beyond the paper: rates and path metrics with 95 % intervals",
        "",
        markdown_table([by[(mp, meth)] for mp in maps for meth in methods if (mp, meth) in by]),
    ]
    return "\n".join(lines)


def _write_csv(summaries: list[dict[str, Any]], path: pathlib.Path) -> None:
    keys = ["method", "map", "episodes", "success_rate", "collision_rate", "timeout_rate", "mean_reward"]
    keys += ["mean_time_s", "mean_path_length_m", "spl"]
    with atomic_open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys + [k + "_ci95_lo" for k in keys[3:]] + [k + "_ci95_hi" for k in keys[3:]])
        for s in summaries:
            w.writerow(
                [s[k] for k in keys] + [s[k + "_ci95"][0] for k in keys[3:]] + [s[k + "_ci95"][1] for k in keys[3:]]
            )


def _bars(summaries: list[dict[str, Any]], maps: Sequence[str], methods: Sequence[str], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {(s["map"], _column(s)): s for s in summaries}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    width = 0.8 / len(methods)
    x = np.arange(len(maps))
    for j, meth in enumerate(methods):
        for ax, key in zip(axes, ("mean_reward", "success_rate"), strict=True):
            vals = np.array([by[(m, meth)][key] for m in maps])
            ci = np.array([by[(m, meth)][key + "_ci95"] for m in maps])
            err = np.abs(ci.T - vals)
            ax.bar(x + j * width, vals, width, yerr=err, capsize=2, label=_title(meth))
    for ax, title in zip(axes, ("average reward per episode (95 % CI)", "success rate (95 % CI)"), strict=True):
        ax.set_xticks(x + width * (len(methods) - 1) / 2)
        ax.set_xticklabels(list(maps))
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def _trajectories(map_name: str, recs: dict[str, EpisodeRecord], path: pathlib.Path) -> None:
    from hybridnav.eval.plots import plot_methods
    from hybridnav.world.registry import load_map

    title = f"{map_name}: episode 0 of every method (start: dot, target: square)"
    plot_methods(load_map(map_name), {_title(m): r for m, r in recs.items()}, path, title)
