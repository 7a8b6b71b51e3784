"""The same benchmark with the local process pool and with Ray on this machine, and what N machines would take.

    .venv/bin/python bench/ray_vs_local.py [--episodes 30] [--out results/ray_vs_local.json]

Runs `hybridnav benchmark --maps map2 --methods navigation hybrid sac --episodes E` with `--backend local` and with
`--backend ray` (a local Ray instance on the same cores), in this order, and times each whole command (Ray's start
included). The per-episode figures of the local run (wall time x workers / episodes = CPU seconds per episode)
give the expected wall time on N machines of C cores: Ray's fixed overhead + episodes x s / (N x C).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time


def run(backend: str, episodes: int, out: pathlib.Path) -> float:
    cmd = [sys.executable, "-m", "hybridnav.cli", "benchmark", "--maps", "map2", "--methods", "navigation", "hybrid",
           "sac", "--episodes", str(episodes), "--backend", backend, "--out", str(out)]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as d:
        local = run("local", args.episodes, pathlib.Path(d) / "local")
        ray = run("ray", args.episodes, pathlib.Path(d) / "ray")
        rows = json.loads((pathlib.Path(d) / "local" / "results.json").read_text())
        keys = ("method", "map", "episodes", "success_rate", "collision_rate", "mean_reward", "spl")
        other = json.loads((pathlib.Path(d) / "ray" / "results.json").read_text())
        same = [{k: r[k] for k in keys} for r in rows] == [{k: r[k] for k in keys} for r in other]
    episodes = 3 * args.episodes
    cpu_s = sum(r["wall_s"] for r in rows) * cores / episodes  # the pool kept every core busy
    t0 = time.perf_counter()  # Ray's own start and stop, for the N-machine estimate
    subprocess.run([sys.executable, "-c", "import ray; ray.init(include_dashboard=False); ray.shutdown()"],
                   check=True, capture_output=True)  # fmt: skip
    overhead = time.perf_counter() - t0
    rec = {
        "episodes": episodes,
        "cores": cores,
        "local_wall_s": local,
        "ray_wall_s": ray,
        "ray_start_s": overhead,
        "cpu_s_per_episode": cpu_s,
        "expected_wall_s": {f"{n} x 16 cores": overhead + episodes * cpu_s / (n * 16) for n in (1, 4, 16)},
        "same_results": same,
    }
    print(json.dumps(rec, indent=1))
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(rec, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
