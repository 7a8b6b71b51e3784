"""Copy trained policies into the package and write their provenance table.

Usage: python bench/ship_policies.py RUN_DIR [RUN_DIR ...]   (each a ``hybridnav train --out`` folder)

Each run's ``best_policy.npz`` (the best of the periodic evaluations on seeds 50000+, which are disjoint from
``hybridnav evaluate``'s seeds 0..N-1) becomes ``src/hybridnav/policy/pretrained/<map>_<method>.npz``;
``README.md`` there lists the command, seed, env steps at selection, total steps and minutes of each.
"""

from __future__ import annotations

import json
import pathlib
import re
import sys

from hybridnav.config import from_mapping
from hybridnav.learning.config import TrainConfig, train_command
from hybridnav.policy import NumpyPolicy

DEST = pathlib.Path(__file__).resolve().parents[1] / "src" / "hybridnav" / "policy" / "pretrained"


def main(runs: list[str]) -> None:
    DEST.mkdir(parents=True, exist_ok=True)
    table = DEST / "README.md"
    rows: dict[str, str] = {}
    if table.exists():
        for line in table.read_text().splitlines():
            cells = [c.strip() for c in line.split("|")]
            if line.startswith("| map") and not line.startswith("| map |"):
                rows[f"{cells[1]}_{cells[3]}"] = line
    for run in runs:
        r = pathlib.Path(run)
        s = json.loads((r / "train.json").read_text())
        best = s["best_eval"]
        m = s["meta"]["map"]
        meth = s["meta"]["method"]
        if s["config"].get("robust") and not meth.endswith("_robust"):  # (older runs did not say so in meta)
            meth += "_robust"
        # the command as the run recorded it (with that day's defaults), its output folder named as in README
        recorded = s["meta"].get("command") or train_command(from_mapping(TrainConfig, s["config"]), "OUT")
        command = re.sub(r"--out \S+", f"--out runs/{m}_{meth}", recorded)
        if meth == "dagger":  # dagger's budget is its iterations; --steps (recorded by older versions) is unused
            command = re.sub(r"--steps \d+ ", "", command)
        src = r / ("policy.npz" if meth == "bc" else "best_policy.npz")
        # the policy carries the command that made it, with the run folder as README names it (no local paths)
        pol = NumpyPolicy.load(src)
        pol.meta["command"] = command
        pol.meta["method"] = meth
        pol.save(DEST / f"{m}_{meth}.npz")
        rows[f"{m}_{meth}"] = (
            f"| {m} | {s['meta']['beams']} | {meth} | {s['meta']['seed']} | `{command}` | "
            f"{best.get('steps', best.get('labelled_steps'))} | {s['env_steps']} | {s['wall_s'] / 60:.1f} | "
            f"{best['success_rate']:.3f} |"
        )
    head = (
        "# Shipped policies\n\n"
        "Deployable numpy actors (`hybridnav.policy.NumpyPolicy`), one per paper map and method, trained\n"
        "on this project's simulator and selected as the best periodic evaluation (40 episodes, seeds 50000+)\n"
        "of the run (BC: the cloned actor itself).\n"
        "Written by `bench/ship_policies.py`; evaluate with `hybridnav evaluate --method METHOD --map MAP`.\n\n"
        "| map | beams | method | seed | command | env steps at selection | env steps trained | minutes (2-core CPU) "
        "| selection success |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    table.write_text(head + "\n".join(rows[k] for k in sorted(rows)) + "\n")
    print(f"wrote {', '.join(sorted(rows))} into {DEST}")


if __name__ == "__main__":
    main(sys.argv[1:])
