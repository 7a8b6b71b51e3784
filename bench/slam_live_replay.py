"""Live SLAM on a recorded bag, paced as the robot recorded it: the bag's /odom and /scan fed to the live node's core
(`ros slam` / `ros2 slam` without their transport: the same queue, matcher thread, map thread and final map) at
the bag's own rate times --rate. Says whether the matcher kept up (scans dropped because the next one arrived
first), the match time per scan, and, with --relations, the final map's relation error.

Usage: python bench/slam_live_replay.py BAG OUT_DIR [--rate 1.0] [--relations FILE] [--json FILE] [--max-s S]
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("bag", type=pathlib.Path)
    p.add_argument("out", type=pathlib.Path)
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--relations", type=pathlib.Path)
    p.add_argument("--json", type=pathlib.Path)
    p.add_argument("--max-s", type=float, default=math.inf, help="stop after this much of the drive (s)")
    args = p.parse_args(argv)
    from hybridnav.node.slam import SlamCore, SlamNodeParams, warm_up
    from hybridnav.slam.logs import _bag_messages, _stamp, _yaw
    from hybridnav.types import LaserScan, Pose2D

    params = SlamNodeParams(out=str(args.out), save_every_s=0.0)
    warm_up(params)  # as the nodes do before they subscribe
    core = SlamCore(params, lambda g, t: None, lambda q, t: None)
    core.start()
    wall0 = time.monotonic()
    t_first: float | None = None
    fed = 0
    late_s = 0.0
    for topic, msg, t_ns in _bag_messages(args.bag, {"/scan", "/odom"}):
        if msg is None:
            continue
        t = _stamp(msg.header, t_ns)
        if t_first is None:
            t_first = t
        if t - t_first > args.max_s:
            break
        due = wall0 + (t - t_first) / args.rate
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)
        else:
            late_s = max(late_s, now - due)
        if topic == "/odom":
            q = msg.pose.pose
            core.on_odom(Pose2D(q.position.x, q.position.y, _yaw(q.orientation)), t)
        else:
            n = len(msg.ranges)
            angles = msg.angle_min + msg.angle_increment * np.arange(n)
            core.on_scan(LaserScan(np.asarray(msg.ranges, float), angles, msg.range_min, msg.range_max), t)
            fed += 1
            if fed % 200 == 0:
                el = time.monotonic() - wall0
                print(f"\r  replay: {fed} scans in {el:.0f} s, {core.counts['dropped_late']} dropped", end="",
                      file=sys.stderr)  # fmt: skip
    time.sleep(1.0)  # the last scan's match
    replay_s = time.monotonic() - wall0
    summary = core.shutdown()
    rec: dict[str, object] = {
        "bag": args.bag.name, "rate": args.rate, "scans_fed": fed, "replay_wall_s": replay_s,
        "drive_s": (t - t_first) if t_first is not None else 0.0, "player_late_max_s": late_s,
        "counts": summary["counts"], "match_ms": summary.get("match_ms"), "doubt": summary.get("doubt"),
    }  # fmt: skip
    if args.relations is not None:
        from hybridnav.slam.metrics import read_poses, read_relations, score_relations

        times, poses = read_poses(args.out / "poses.txt")
        rec["relations"] = score_relations(times, poses, read_relations(args.relations)).as_dict()
    c = summary["counts"]
    print(f"\n  replay: {fed} scans fed at {args.rate}x in {replay_s:.0f} s; {c['scans']} matched, "
          f"{c['dropped_late']} dropped late, {c['keyframes']} keyframes", file=sys.stderr)  # fmt: skip
    if "relations" in rec:
        r = rec["relations"]
        assert isinstance(r, dict)
        print(f"  relations: {r['trans_mean_m']:.4f} m, {r['rot_mean_deg']:.3f} deg", file=sys.stderr)
    if args.json is not None:
        args.json.write_text(json.dumps(rec, indent=1, default=lambda o: None if not math.isfinite(o) else o))
    return 0


if __name__ == "__main__":
    sys.exit(main())
