"""Reports of an evaluation: the summary JSON, the per-episode JSON, a markdown table and a trajectory PNG."""

from __future__ import annotations

import json
import math
import pathlib
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from hybridnav.eval.runner import EpisodeRecord
from hybridnav.io import atomic_write_text
from hybridnav.world.maps import WorldMap


def write_outputs(
    summary: dict[str, Any],
    records: Sequence[EpisodeRecord],
    json_path: str | pathlib.Path,
    world: WorldMap | None = None,
) -> list[str]:
    """Write the summary JSON, the episodes JSON, a markdown table and, with ``world``, a PNG of the kept
    trajectories next to it; returns the paths written."""
    json_path = pathlib.Path(json_path)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json_path, json.dumps(summary, indent=1))
    episodes_path = json_path.with_name(json_path.stem + "_episodes.json")
    atomic_write_text(episodes_path, json.dumps([asdict(r) for r in records]))
    md = json_path.with_suffix(".md")
    atomic_write_text(md, markdown_table([summary]))
    written = [str(json_path), str(episodes_path), str(md)]
    if world is not None and any(r.trajectory for r in records):
        from hybridnav.eval.plots import plot_outcomes

        png = json_path.with_suffix(".png")
        plot_outcomes(
            world, [r for r in records if r.trajectory], png, title=f"{summary['method']} on {summary['map']}"
        )
        written.append(str(png))
    return written


def _fmt(summary: dict[str, Any], name: str, pct: bool = False) -> str:
    v = summary[name]
    lo, hi = summary[name + "_ci95"]
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if pct:
        return f"{100 * v:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"
    n = summary.get(name + "_n")
    shown = f"{v:.2f} [{lo:.2f}, {hi:.2f}]"
    return shown if n is None or n == summary.get("episodes") else f"{shown} (n={n})"


def markdown_table(summaries: Sequence[dict[str, Any]]) -> str:
    """A markdown table of evaluate summaries (values with their 95% intervals)."""
    rows = [
        "| method | map | episodes | success | collision | timeout | mean reward | time to goal (s) | path (m) | SPL |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        rows.append(
            f"| {s.get('column', s['method'])} | {s['map']} | {s['episodes']} | {_fmt(s, 'success_rate', True)} | "
            f"{_fmt(s, 'collision_rate', True)} | {_fmt(s, 'timeout_rate', True)} | {_fmt(s, 'mean_reward')} | "
            f"{_fmt(s, 'mean_time_s')} | {_fmt(s, 'mean_path_length_m')} | {_fmt(s, 'spl')} |"
        )
    return "\n".join(rows) + "\n"


class EpisodeSink:
    """Each finished episode appended (one JSON line, flushed) to ``<json stem>_episodes.partial.jsonl`` as it
    arrives, so that a run that dies (a worker, the machine, an output that fails at the end) keeps them; the file
    goes once the final outputs are written."""

    def __init__(self, json_path: str) -> None:
        from hybridnav.io import check_writable

        check_writable(json_path, "--json")
        p = pathlib.Path(json_path)
        self.path = p.with_name(p.stem + "_episodes.partial.jsonl")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w")  # noqa: SIM115 - closed in done()

    def write(self, rec: Any) -> None:
        self._f.write(json.dumps(asdict(rec)) + "\n")
        self._f.flush()

    def done(self) -> None:
        self._f.close()
        self.path.unlink(missing_ok=True)
