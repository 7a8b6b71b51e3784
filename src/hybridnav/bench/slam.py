"""``hybridnav bench slam``: build a map from a benchmark drive, score it against the benchmark's relations and
time it, in one process on this machine."""

from __future__ import annotations

import os
import pathlib
import platform
import sys
import tempfile
from typing import Any

#: published on the Intel Research Lab set (mean +/- std): Hess et al. 2016 (Table II), Kuemmerle et al. 2009
PUBLISHED_INTEL = {
    "cartographer": {"trans_m": (0.0229, 0.0239), "rot_deg": (0.453, 1.335), "wall_s": 179.0},
    "graph_mapping": {"trans_m": (0.031, 0.026), "rot_deg": (1.3, 4.7)},
    "gmapping": {"trans_m": (0.070, 0.083)},
    "scan_matching_only": {"trans_m": (0.220, 0.296)},
}


def bench_slam(log: str, relations: str, out: str | None = None, baselines: bool = True) -> dict[str, Any]:
    """Build (``hybridnav slam build``'s defaults), score, time; the record for ``results/``. ``baselines``: also
    score the raw odometry and the same mapper without loop closure."""
    import time

    from hybridnav.slam.build import print_progress, run_build
    from hybridnav.slam.logs import read_drive
    from hybridnav.slam.metrics import read_relations, score_relations

    rel = read_relations(relations)
    t0 = time.perf_counter()
    drive = read_drive(log)
    read_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(out or tmp)
        r = run_build(drive, folder, progress=print_progress)
        print(file=sys.stderr)
    s = score_relations(r.scan_times, r.scan_poses, rel)
    st = r.stats
    rec: dict[str, Any] = {
        "bench": "slam",
        "log": os.path.basename(log),
        "relations": s.as_dict(),
        "scans": st["scans_used"],
        "keyframes": st["keyframes"],
        "loop_closures": st["loop_closures"],
        "wall_s": st["wall_s"],
        "read_s": read_s,
        "ms_per_scan": st["ms_per_scan"],
        "drive_s": st["drive_s"],
        "real_time_factor": st["real_time_factor"],
        "timing_s": st["timing_s"],
        "ms_per_keyframe": {
            "matcher": 1e3 * st["timing_s"]["match_s"] / max(st["keyframes"], 1),
            "loop_search": 1e3 * st["timing_s"]["loop_s"] / max(st["keyframes"], 1),
            "solver": 1e3 * st["timing_s"]["solver_s"] / max(st["keyframes"], 1),
        },
        "ms_per_scan_rematch": 1e3 * st["timing_s"]["rematch_s"] / max(st["scans_used"], 1),
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine()},
        "published_intel": PUBLISHED_INTEL,
    }
    if baselines:
        from hybridnav.slam.mapper import SlamConfig, build_map

        no_loops = build_map(drive, SlamConfig(loop_search_distance_m=0.0))
        rec["baselines"] = {
            "odometry": score_relations(drive.times, drive.odom, rel).as_dict(),
            "without_loop_closure": score_relations(no_loops.scan_times, no_loops.scan_poses, rel).as_dict(),
        }
    print(
        f"  {s.relations} relations: translation {s.trans_mean_m:.4f} +/- {s.trans_std_m:.4f} m, rotation "
        f"{s.rot_mean_deg:.3f} +/- {s.rot_std_deg:.3f} deg; {st['wall_s']:.1f} s for {st['drive_s']:.0f} s of drive "
        f"({st['real_time_factor']:.0f}x real time)",
        file=sys.stderr,
    )
    return rec
