"""Scan -> /cmd_vel latency over ROS 2 (DDS): `hybridnav ros2 sim --map map2 --seed 0` and `hybridnav ros2 navigate`
as separate processes on a domain of their own, one episode to the target per case; the node's own figures
(scan arrival in the callback -> publication of the first command computed from it; compute time per tick).

    .venv/bin/python bench/ros2_latency.py [--out results/ros2_latency.json]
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

CASES = [
    ("fixed 10 Hz timer (default)", "threshold", False),
    ("fixed 10 Hz timer (default)", "onnx", False),
    ("publish_on_scan:=true", "threshold", True),
    ("publish_on_scan:=true", "onnx", True),
]


def run_case(detector: str, on_scan: bool, domain: int, tmp: pathlib.Path) -> dict:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    stats = tmp / f"stats_{domain}.json"
    cli = [sys.executable, "-m", "hybridnav.cli"]
    sim = subprocess.Popen([*cli, "ros2", "sim", "--map", "map2", "--seed", "0", "--exit-when-done"], env=env)
    nav = subprocess.Popen(
        [*cli, "ros2", "navigate", "-p", f"detector:={detector}", "-p", f"publish_on_scan:={str(on_scan).lower()}",
         "-p", "use_sim_time:=true", "-p", f"stats_file:={stats}"],
        env=env,
    )  # fmt: skip
    try:
        sim.wait(timeout=120)
    finally:
        time.sleep(0.5)
        nav.send_signal(2)
        nav.wait(timeout=30)
    return json.loads(stats.read_text())["latency"]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for k, (publishing, detector, on_scan) in enumerate(CASES):
            lat = run_case(detector, on_scan, 150 + k, pathlib.Path(d))
            rows.append({"publishing": publishing, "detector": detector, **lat})
            print(
                f"{publishing:28s} {detector:9s} median {lat['median_ms']:6.1f} ms  p95 {lat['p95_ms']:6.1f} ms  "
                f"compute {lat['step_median_ms']:.1f} ms ({lat['step_p95_ms']:.1f})  n={lat['samples']}",
                flush=True,
            )
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
