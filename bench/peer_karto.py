"""The SLAM peer: yag-slam (OpenKarto's scan matcher + SPA; PyPI, GPL-3.0) on a CARMEN log, in its own virtual
environment and process (`make peer-karto`); hybridnav never imports it. Writes one line per scan, `t x y yaw`
(s, m, rad), as `hybridnav slam build`'s poses.txt: keyframes get the graph's optimized pose, the other scans
their keyframe's pose and the odometry since (yag-slam matches keyframes only).

Usage: .venv-karto/bin/python bench/peer_karto.py LOG OUT_POSES [--travel-m 0.2] [--heading-rad 0.2]
       [--max-range-m 20]
"""

from __future__ import annotations

import argparse
import io
import lzma
import math
import pathlib
import sys
import tarfile
import time

import numpy as np


def _open(path: pathlib.Path) -> io.TextIOBase:
    if path.name.endswith((".tar.xz", ".tar.gz", ".tar")):
        tar = tarfile.open(path)  # noqa: SIM115 (the caller closes the stream it reads)
        member = next(m for m in tar.getmembers() if m.isfile())
        raw = tar.extractfile(member)
        assert raw is not None
        return io.TextIOWrapper(raw, errors="replace")
    if path.suffix == ".xz":
        return lzma.open(path, "rt", errors="replace")  # type: ignore[return-value]
    return open(path, errors="replace")


def read_flaser(path: pathlib.Path) -> tuple[list[float], list[np.ndarray], np.ndarray]:
    """The FLASER lines: stamps (the first timestamp, as the benchmark's relations name them), ranges, odometry."""
    times: list[float] = []
    ranges: list[np.ndarray] = []
    odom: list[tuple[float, float, float]] = []
    with _open(path) as f:
        for line in f:
            parts = line.split()
            if not parts or parts[0] != "FLASER":
                continue
            n = int(parts[1])
            rest = parts[2 + n :]
            if len(rest) < 7:
                continue
            if times and float(rest[6]) <= times[-1]:
                continue  # a repeated stamp, as hybridnav's reader skips it
            ranges.append(np.array(parts[2 : 2 + n], float))
            odom.append((float(rest[3]), float(rest[4]), float(rest[5])))
            times.append(float(rest[6]))
    return times, ranges, np.asarray(odom)


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], 2 * math.pi)])


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.remainder(a[2] + b[2], 2 * math.pi)])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="yag-slam (OpenKarto) on a CARMEN log")
    p.add_argument("log", type=pathlib.Path)
    p.add_argument("out", type=pathlib.Path)
    p.add_argument("--travel-m", type=float, default=0.2)
    p.add_argument("--heading-rad", type=float, default=0.2)
    p.add_argument("--max-range-m", type=float, default=20.0)
    args = p.parse_args(argv)
    from yag_slam.graph_slam import GraphSlam
    from yag_slam.helpers import default_config, default_config_loop
    from yag_slam.models import LocalizedRangeScan
    from yag_slam.scan_matching import Scan2DMatcherCpp

    times, ranges, odom = read_flaser(args.log)
    t0 = time.perf_counter()
    cfg = dict(default_config, range_threshold=args.max_range_m)
    loop_cfg = dict(default_config_loop, range_threshold=args.max_range_m)
    slam = GraphSlam(Scan2DMatcherCpp(cfg), Scan2DMatcherCpp(loop_cfg, loop=True))
    keyframes: list[tuple[int, LocalizedRangeScan]] = []
    last: np.ndarray | None = None
    for i, (r, o) in enumerate(zip(ranges, odom, strict=True)):
        if last is not None:
            d = between(last, o)
            if math.hypot(d[0], d[1]) < args.travel_m and abs(d[2]) < args.heading_rad:
                continue
        n = r.shape[0]
        inc = math.pi / n
        scan = LocalizedRangeScan(r, -math.pi / 2, -math.pi / 2 + (n - 1) * inc, inc, 0.0, 81.0, args.max_range_m,
                                  float(o[0]), float(o[1]), float(o[2]))  # fmt: skip
        slam.process_scan(scan)
        keyframes.append((i, scan))
        last = o
        if len(keyframes) % 200 == 0:
            print(f"\r  karto: {i + 1}/{len(times)} scans, {len(keyframes)} keyframes", end="", file=sys.stderr)
    wall = time.perf_counter() - t0
    kf_idx = np.array([i for i, _ in keyframes])
    kf_pose = np.array([[s.corrected_pose.x, s.corrected_pose.y, s.corrected_pose.euler[-1]] for _, s in keyframes])
    lines = []
    for i, t in enumerate(times):
        q = max(0, int(np.searchsorted(kf_idx, i, side="right")) - 1)
        pose = compose(kf_pose[q], between(odom[kf_idx[q]], odom[i]))
        lines.append(f"{t:.6f} {pose[0]:.6f} {pose[1]:.6f} {pose[2]:.6f}\n")
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text("".join(lines))
    tmp.replace(args.out)
    print(f"\n  karto: {len(times)} scans, {len(keyframes)} keyframes, {wall:.1f} s", file=sys.stderr)
    print(f"wall_s {wall:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
