"""``hybridnav experiment target-error``: success and reward against the error of the target's map position.

Why the paper's hybrid exists, as one figure: the map-based navigator drives to where the map says the target is,
which a person marked by hand (:class:`~hybridnav.conditions.TargetError`, a Gaussian of ``sigma`` m per axis);
the learned policy needs no map position at all; the hybrid uses the map to get near and the camera to finish.
Every (map, error, method) cell runs the same seeded episodes. A finished cell is read back from
``out/cells/<map>_<method>_<error>.json`` instead of being run again, so an interrupted experiment continues.
Written: ``results.csv``, ``results.json``, ``summary.md`` and, per map, ``<map>.png`` (success and mean reward
against the error, with 95 % intervals).
"""

from __future__ import annotations

import csv
import json
import pathlib
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from hybridnav.conditions import IDEAL, Conditions, make_conditions
from hybridnav.distributed import Backend
from hybridnav.eval.runner import evaluate, shared_pool
from hybridnav.eval.spec import RunSpec
from hybridnav.explore.cache import with_built_map
from hybridnav.io import atomic_open, atomic_write_text
from hybridnav.navigation.factory import method_spec

DEFAULT_ERRORS = (0.0, 0.1, 0.2, 0.3, 0.5)
DEFAULT_METHODS = ("navigation", "hybrid", "sac_bc")


def target_error_experiment(
    out: str | pathlib.Path,
    maps: Sequence[str] = ("map2", "map3"),
    errors: Sequence[float] = DEFAULT_ERRORS,
    methods: Sequence[str] = DEFAULT_METHODS,
    episodes: int = 100,
    seed: int = 0,
    workers: int | None = None,
    detector: str = "threshold",
    progress: bool = True,
    conditions: Conditions = IDEAL,
    backend: Backend | None = None,
) -> list[dict[str, Any]]:
    """Run (or read back) every cell and write the files listed in the module docstring; returns the rows."""
    if any(not (e >= 0 and np.isfinite(e)) for e in errors):
        raise ValueError(f"target errors must be finite and >= 0 m, got {list(errors)}")
    out = pathlib.Path(out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    cells = [(m, meth, e) for m in maps for e in errors for meth in methods]
    with shared_pool(workers, backend) as pool:  # one set of worker processes for every cell
        for k, (m, meth, e) in enumerate(cells):
            path = out / "cells" / f"{m}_{meth}_{e:g}.json"
            if path.exists():
                summary = json.loads(path.read_text())
            else:
                if progress:
                    print(f"[{k + 1}/{len(cells)}] {meth} on {m}, target error {e:g} m", file=sys.stderr)
                run = RunSpec.create(
                    meth,
                    m,
                    episodes,
                    seed,
                    detector=detector if "detector" in method_spec(meth).reads else None,
                    conditions=with_built_map(make_conditions(e, base=conditions), m, None, seed),
                    backend=backend,
                    workers=workers,
                )
                summary, _ = evaluate(run, progress=progress, pool=pool)
                atomic_write_text(path, json.dumps(summary, indent=1))
            rows.append({"map": m, "method": meth, "target_error_m": e, **_row(summary)})
    atomic_write_text(out / "results.json", json.dumps(rows, indent=1))
    _write_csv(rows, out / "results.csv")
    atomic_write_text(out / "summary.md", summary_markdown(rows, episodes, seed, detector))
    for m in maps:
        _plot(m, [r for r in rows if r["map"] == m], methods, out / f"{m}.png")
    return rows


def _row(summary: dict[str, Any]) -> dict[str, Any]:
    keys = ("success_rate", "collision_rate", "timeout_rate", "mean_reward", "spl")
    row: dict[str, Any] = {k: summary[k] for k in keys}
    row.update({k + "_ci95": summary[k + "_ci95"] for k in ("success_rate", "mean_reward")})
    row["episodes"] = summary["episodes"]
    return row


def _write_csv(rows: list[dict[str, Any]], path: pathlib.Path) -> None:
    keys = ["map", "method", "target_error_m", "episodes", "success_rate", "collision_rate", "timeout_rate"]
    keys += ["mean_reward", "spl"]
    with atomic_open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*keys, "success_lo", "success_hi", "reward_lo", "reward_hi"])
        for r in rows:
            w.writerow([r[k] for k in keys] + [*r["success_rate_ci95"], *r["mean_reward_ci95"]])


def summary_markdown(rows: list[dict[str, Any]], episodes: int, seed: int, detector: str) -> str:
    """Success (and mean reward) of each method per map and target error, as markdown tables."""
    lines = [
        f"# Success against the target-position error ({episodes} episodes per cell, seed {seed}, detector {detector})",
        "",
        "Gaussian error of sigma m per axis on the target position the map-based methods get; success is the true",
        "target within 0.3 m. Cells: success rate [95 % CI], mean reward.",
    ]
    for m in dict.fromkeys(r["map"] for r in rows):
        mine = [r for r in rows if r["map"] == m]
        methods = list(dict.fromkeys(r["method"] for r in mine))
        errors = list(dict.fromkeys(r["target_error_m"] for r in mine))
        lines += ["", f"## {m}", "", "| sigma (m) | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
        for e in errors:
            cells = []
            for meth in methods:
                r = next(x for x in mine if x["method"] == meth and x["target_error_m"] == e)
                lo, hi = r["success_rate_ci95"]
                cells.append(f"{r['success_rate']:.3f} [{lo:.2f}, {hi:.2f}], {r['mean_reward']:.1f}")
            lines.append(f"| {e:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _plot(map_name: str, rows: list[dict[str, Any]], methods: Sequence[str], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.eval.plots import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
    for meth in methods:
        mine = sorted((r for r in rows if r["method"] == meth), key=lambda r: r["target_error_m"])
        x = [r["target_error_m"] for r in mine]
        for ax, key in zip(axes, ("success_rate", "mean_reward"), strict=True):
            y = np.array([r[key] for r in mine])
            ci = np.array([r[key + "_ci95"] for r in mine])
            ax.plot(x, y, "o-", label=meth)
            ax.fill_between(x, ci[:, 0], ci[:, 1], alpha=0.15)
    for ax, title in zip(axes, ("success rate (95 % CI)", "mean reward per episode (95 % CI)"), strict=True):
        ax.set_xlabel("target position error sigma per axis (m)")
        ax.set_title(f"{map_name}: {title}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    save_figure(fig, path)
