"""``hybridnav experiment slope``: the paper's tanh slope factor against oscillation (section 4.3.2, Figs. 22-23).

At deployment the paper multiplies the tanh input of the policy's output by a factor in (0, 1] to damp the robot's
oscillation. Here the learned policy drives the same seeded episodes with each slope, without latency and with
latency plus the TurtleBot3's acceleration limits (2.5 m/s^2, 3.2 rad/s^2), as on a real robot. Per cell: success,
time to goal, sign changes of the commanded turn rate per metre and the mean |dw| per control period. Written:
``results.csv``, ``results.json``, ``summary.md``, ``trajectories.png`` (episode 0 with every slope, like the
paper's Fig. 23) and ``oscillation.png``.
"""

from __future__ import annotations

import csv
import json
import pathlib
import sys
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from hybridnav.conditions import IDEAL, TB3_ACCELERATION, Conditions, make_conditions
from hybridnav.distributed import Backend
from hybridnav.eval.runner import EpisodeRecord, evaluate, shared_pool
from hybridnav.eval.spec import RunSpec
from hybridnav.eval.stats import bootstrap_interval
from hybridnav.explore.cache import with_built_map
from hybridnav.io import atomic_open, atomic_write_text

DEFAULT_SLOPES = (1.0, 0.75, 0.5, 0.25)
#: the TurtleBot3 Burger's acceleration limits (its DWA configuration), on when latency is


def slope_experiment(
    out: str | pathlib.Path,
    map_name: str = "map1",
    slopes: Sequence[float] = DEFAULT_SLOPES,
    latency: tuple[int, int] = (2, 1),
    method: str = "sac_bc",
    episodes: int = 100,
    seed: int = 0,
    workers: int | None = None,
    detector: str = "threshold",
    policy: str | None = None,
    progress: bool = True,
    conditions: Conditions = IDEAL,
    backend: Backend | None = None,
) -> list[dict[str, Any]]:
    """Run every (latency, slope) cell and write the files listed in the module docstring; returns the rows."""
    if any(not 0.0 < s <= 1.0 for s in slopes):
        raise ValueError(f"slopes must be in (0, 1], got {list(slopes)}")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases: list[tuple[str, Conditions]] = [("none" if conditions is IDEAL else conditions.name, conditions)]
    if any(latency):
        lat = replace(make_conditions(latency=latency, base=conditions), acceleration=TB3_ACCELERATION)
        cases.append((f"{latency[0]}+{latency[1]} periods, acceleration limits", lat))
    rows: list[dict[str, Any]] = []
    firsts: dict[tuple[str, float], EpisodeRecord] = {}
    with shared_pool(workers, backend) as pool:  # one set of worker processes for every cell
        for label, cond in cases:
            for s in slopes:
                if progress:
                    print(f"{method} on {map_name}, slope {s:g}, latency {label}", file=sys.stderr)
                opts: dict[str, Any] = {"slope": s}
                if policy:
                    opts["policy"] = policy
                run = RunSpec.create(
                    method,
                    map_name,
                    episodes,
                    seed,
                    options=opts,
                    detector=detector,
                    conditions=with_built_map(cond, map_name, None, seed),
                    backend=backend,
                    workers=workers,
                    keep_trajectories=1,
                )
                summary, recs = evaluate(run, progress=progress, pool=pool)
                firsts[(label, s)] = recs[0]
                row = {"latency": label, "slope": s, **_row(summary, recs)}
                rows.append(row)
    atomic_write_text(out / "results.json", json.dumps(rows, indent=1))
    with atomic_open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[k for k in rows[0] if not k.endswith("_ci95")])
        w.writeheader()
        w.writerows([{k: v for k, v in r.items() if not k.endswith("_ci95")} for r in rows])
    atomic_write_text(out / "summary.md", summary_markdown(rows, map_name, method, episodes, seed))
    _plots(rows, firsts, map_name, out)
    return rows


def _row(summary: dict[str, Any], recs: list[EpisodeRecord]) -> dict[str, Any]:
    sc, sc_ci = bootstrap_interval([r.w_sign_changes_per_m for r in recs])
    dw, dw_ci = bootstrap_interval([r.mean_abs_dw_radps for r in recs])
    return {
        "episodes": summary["episodes"],
        "success_rate": summary["success_rate"],
        "success_rate_ci95": summary["success_rate_ci95"],
        "mean_time_s": summary["mean_time_s"],
        "mean_time_s_ci95": summary["mean_time_s_ci95"],
        "mean_time_s_n": summary["mean_time_s_n"],
        "w_sign_changes_per_m": sc,
        "w_sign_changes_per_m_ci95": list(sc_ci),
        "mean_abs_dw_radps": dw,
        "mean_abs_dw_radps_ci95": list(dw_ci),
    }


def summary_markdown(rows: list[dict[str, Any]], map_name: str, method: str, episodes: int, seed: int) -> str:
    lines = [
        f"# Tanh slope against oscillation: {method} on {map_name} ({episodes} episodes per cell, seed {seed})",
        "",
        "| latency | slope | success [95 % CI] | time to goal (s) [95 % CI] (n) | w sign changes per m | mean abs dw "
        "(rad/s per period) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lo, hi = r["success_rate_ci95"]
        tlo, thi = r["mean_time_s_ci95"]
        slo, shi = r["w_sign_changes_per_m_ci95"]
        dlo, dhi = r["mean_abs_dw_radps_ci95"]
        lines.append(
            f"| {r['latency']} | {r['slope']:g} | {r['success_rate']:.3f} [{lo:.2f}, {hi:.2f}] | "
            f"{r['mean_time_s']:.1f} [{tlo:.1f}, {thi:.1f}] ({r['mean_time_s_n']}) | "
            f"{r['w_sign_changes_per_m']:.2f} [{slo:.2f}, {shi:.2f}] | {r['mean_abs_dw_radps']:.3f} "
            f"[{dlo:.3f}, {dhi:.3f}] |"
        )
    return "\n".join(lines) + "\n"


def _plots(
    rows: list[dict[str, Any]], firsts: dict[tuple[str, float], EpisodeRecord], map_name: str, out: pathlib.Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.eval.plots import map_axes, save_figure
    from hybridnav.world.registry import load_map

    labels = list(dict.fromkeys(r["latency"] for r in rows))
    world = load_map(map_name)
    for k, label in enumerate(labels):
        fig, ax = map_axes(world, title=f"{map_name}, episode 0, latency {label}: one trajectory per slope")
        for (lab, s), rec in firsts.items():
            if lab != label:
                continue
            t = np.array(rec.trajectory)
            ax.plot(t[:, 0], t[:, 1], "-", lw=1.5, label=f"slope {s:g}")
        rec0 = next(r for (lab, _), r in firsts.items() if lab == label)
        ax.plot(rec0.start[0], rec0.start[1], "o", color="k", ms=5)
        ax.plot(rec0.goal[0], rec0.goal[1], "s", color="tab:red", ms=7)
        ax.legend(fontsize=8)
        save_figure(fig, out / ("trajectories.png" if k == 0 else "trajectories_latency.png"))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
    for label in labels:
        mine = [r for r in rows if r["latency"] == label]
        x = [r["slope"] for r in mine]
        for ax, key in zip(axes, ("w_sign_changes_per_m", "mean_time_s"), strict=True):
            y = np.array([r[key] for r in mine])
            ci = np.array([r[key + "_ci95"] for r in mine])
            ax.errorbar(x, y, yerr=np.abs(ci.T - y), fmt="o-", capsize=3, label=f"latency {label}")
    axes[0].set_title("sign changes of w per metre (95 % CI)", fontsize=9)
    axes[1].set_title("time to goal (s, successful episodes, 95 % CI)", fontsize=9)
    for ax in axes:
        ax.set_xlabel("tanh slope factor")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    save_figure(fig, out / "oscillation.png")
