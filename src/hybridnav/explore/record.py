"""The end of an exploration: the map of what was mapped (the graph optimized, every scan matched to the final
map) and ``explore.json``'s record, scored against the simulator's truth."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np

from hybridnav.explore.config import ExploreResult
from hybridnav.explore.score import map_match, mapped_share, trajectory_errors
from hybridnav.explore.tracking import mapped_again

Progress = Callable[[dict[str, Any]], None]


def finish_exploration(ex: Any, reason: str, progress: Progress | None) -> ExploreResult:
    """The map of what was mapped (optimized, every scan matched to it) and the record scored against the
    world."""
    from hybridnav.slam.logs import SlamInputError
    from hybridnav.slam.mapper import finish_map
    from hybridnav.slam.output import render_result

    drive = ex.builder.drive(min_scans=1)
    drive.mount = (ex.mount[0], ex.mount[1], 0.0)
    if not ex.mapper.keyframes:
        raise SlamInputError(f"exploring {ex.map_name}: {reason}; no map was made")
    sim_wall = time.perf_counter() - ex.t_wall
    mapper, scan_points, truth, live, free_pts = ex.mapper, ex.scan_points, ex.truth, ex.live, ex.free_pts
    if ex.track.cut is not None:  # the map of what was mapped before the track was lost: the scans before, again
        cut = ex.track.cut
        scan_points, truth, live, free_pts = scan_points[:cut], truth[:cut], live[:cut], free_pts[:cut]
        drive = drive.slice(0, cut)
        if not ex.cfg.relocalize:  # its weak keyframes since are in the graph: the scans before, again
            mapper = mapped_again(ex.slam_cfg, ex.builder.times, ex.odoms, scan_points)
    if progress is not None:
        progress({"stage": "finishing the map: optimizing the graph and matching every scan to it"})
    result = finish_map(mapper, drive, scan_points, ex.t_wall)
    if ex.free_len > 0:
        result.scan_free = free_pts
    grid = render_result(result)
    true = np.asarray(truth)
    start = ex.start
    share = mapped_share(ex.rec.area, ex.rec.area_origin, 0.05, grid.free(), grid.origin, grid.resolution, start)
    ex.rec.curve.append((ex.t, share))
    record = {
        "map": ex.map_name,
        "robot": ex.robot or "turtlebot3_burger",
        "seed": ex.seed,
        "ended": reason,
        "complete": reason.startswith("explored"),
        "interrupted": reason.startswith("interrupted"),
        "time_s": ex.t,
        "mapped_share": share,
        "mapped_share_curve": [[round(a, 2), round(v, 4)] for a, v in ex.rec.curve],
        "distance_m": ex.travelled,
        **trajectory_errors(start, result.scan_poses, np.asarray(live), true),
        "map_match": map_match(grid, ex.world, start, robot_radius_m=ex.env.config.robot.radius_m),
        "start_pose": [float(v) for v in start],
        "goals": ex.n_goals,
        "goals_given_up": ex.n_given_up,
        "scans": len(drive),
        "keyframes": len(mapper.keyframes),
        "loop_closures": mapper.counts["loops"],
        "weak_matches": mapper.counts["weak_matches"],
        "sparse_keyframes": mapper.counts.get("sparse_keyframes", 0),
        "lost_track": sum(1 for e in ex.events if e["event"] == "lost track"),
        "relocalized": ex.track.n_relocalized,
        "events": ex.events,
        "collisions": int(reason.startswith("collision")),
        "reversed_m": ex.reversed_m,
        "returned_home": ex.homing and not ex.home_failed and reason.startswith("explored"),
        "wall_s": time.perf_counter() - ex.t_wall,
        "wall_s_exploring": sim_wall,
        "real_time_factor": ex.t / sim_wall if sim_wall > 0 else None,
        # wall s per simulated s against the map's size: the cost that must not grow with the building
        "cost_curve": [[round(a, 1), k, round(w, 3)] for a, k, w in ex.rec.cost_curve],
        "timing_s": {k: round(v, 3) for k, v in (ex.rec.timing | ex.mapper.timing).items()},
        "config": asdict(ex.cfg),
        "free_area_m2": float(ex.rec.area.sum()) * 0.05**2,
    }
    return ExploreResult(record, result, drive, true, start, ex.rec.frames)
