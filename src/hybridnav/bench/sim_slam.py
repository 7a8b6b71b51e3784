"""``hybridnav bench slam`` without a log: simulated drives of the built-in worlds through rosbag2 files, mapped and
scored against the simulator's truth."""

from __future__ import annotations

import pathlib
from typing import Any

from hybridnav.explore.drive import simulated_drive, truth_from_bag, write_drive_bag
from hybridnav.explore.score import score_sim

#: the SLAM benchmark's simulated maps and the robots that drive them (the Burger's LDS-01, the Limo's X2L)
SIM_CASES = (
    ("map2", None),
    ("turtlebot3_world", None),
    ("aws_small_house", None),
    ("map2", "limo"),
    ("turtlebot3_world", "limo"),
    ("aws_small_house", "limo"),
)


def _world(name: str) -> Any:
    from hybridnav.world.registry import load_map

    return load_map(name)


def bench_sim_slam(
    cases: tuple[tuple[str, str | None], ...] = SIM_CASES, seed: int = 0, progress: Any = None
) -> list[dict[str, Any]]:
    """``hybridnav bench slam`` without a log: each case's drive through a rosbag2 file, mapped with the default
    settings (the sensor's own range), scored against the truth."""
    import tempfile
    import time

    from hybridnav.slam.config import SlamConfig
    from hybridnav.slam.logs import read_bag
    from hybridnav.slam.mapper import build_map
    from hybridnav.slam.metrics import absolute_trajectory_error

    recs = []
    for map_name, robot in cases:
        sd = simulated_drive(map_name, robot, seed=seed)
        with tempfile.TemporaryDirectory() as tmp:
            bag = write_drive_bag(sd, pathlib.Path(tmp) / "drive")
            drive = read_bag(bag)
            _, truth = truth_from_bag(bag)
        t0 = time.perf_counter()
        r = build_map(drive, SlamConfig(max_range_m=min(drive.range_max, SlamConfig().max_range_m)))
        wall = time.perf_counter() - t0
        score = score_sim(r, sd)
        rec = {
            "map": map_name,
            "robot": robot or "turtlebot3_burger",
            "scans": len(drive),
            "path_m": sd.path_m,
            "collided": sd.collided,
            "keyframes": r.stats["keyframes"],
            "loop_closures": r.stats["loop_closures"],
            "ate_bag_truth_m": absolute_trajectory_error(r.scan_poses, truth),
            **score,
            "wall_s": wall,
            "real_time_factor": r.stats["real_time_factor"],
        }
        recs.append(rec)
        if progress is not None:
            progress(rec)
    return recs
