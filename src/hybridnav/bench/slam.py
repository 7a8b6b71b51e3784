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
#: published on Freiburg 079 (the same tables)
PUBLISHED_FR079 = {
    "cartographer": {"trans_m": (0.0452, 0.0354), "rot_deg": (0.538, 0.718), "wall_s": 62.0},
    "graph_mapping": {"trans_m": (0.056, 0.042), "rot_deg": (0.6, 0.6)},
    "gmapping": {"trans_m": (0.061, 0.044)},
    "scan_matching_only": {"trans_m": (0.258, 0.427)},
}


#: the peer's keyframe spacings tried (m, rad): yag-slam's own 0.5 / 0.5 and a denser 0.2 / 0.2
PEER_SETTINGS = ((0.2, 0.2), (0.5, 0.5))


def _peer_paths() -> tuple[pathlib.Path, pathlib.Path]:
    """The peer's runner script (bench/peer_karto.py of a source checkout) and its environment's Python
    (``$HYBRIDNAV_KARTO_PYTHON``, else .venv-karto/bin/python beside the checkout's src/)."""
    import hybridnav

    repo = pathlib.Path(hybridnav.__file__).resolve().parents[2]
    script = repo / "bench" / "peer_karto.py"
    python = pathlib.Path(os.environ.get("HYBRIDNAV_KARTO_PYTHON") or repo / ".venv-karto" / "bin" / "python")
    if not script.is_file():
        raise ValueError(f"bench slam --peer karto: {script} is missing; run it from a source checkout of hybridnav")
    if not python.exists():
        raise ValueError(f"bench slam --peer karto: no peer environment at {python}; make peer-karto makes it "
                         "(or set HYBRIDNAV_KARTO_PYTHON to a Python with yag-slam)")  # fmt: skip
    return script, python


def run_peer(log: str, rel: Any, travel_m: float, heading_rad: float, max_range_m: float) -> dict[str, Any]:
    """yag-slam on ``log`` in its own process; its poses scored against ``rel`` by our evaluator."""
    import subprocess

    from hybridnav.slam.metrics import read_poses, score_relations

    script, python = _peer_paths()
    with tempfile.TemporaryDirectory() as tmp:
        poses = pathlib.Path(tmp) / "poses.txt"
        cmd = [str(python), str(script), log, str(poses), "--travel-m", str(travel_m), "--heading-rad",
               str(heading_rad), "--max-range-m", str(max_range_m)]  # fmt: skip
        p = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, timeout=4 * 3600)
        if p.returncode != 0:
            raise ValueError(f"bench slam --peer karto: the peer failed (exit {p.returncode}); see its output above")
        wall = float(next(ln.split()[1] for ln in p.stdout.splitlines() if ln.startswith("wall_s")))
        times, est = read_poses(poses)
    s = score_relations(times, est, rel)
    return {"travel_m": travel_m, "heading_rad": heading_rad, "relations": s.as_dict(), "wall_s": wall}


def bench_slam(
    log: str, relations: str, out: str | None = None, baselines: bool = True, peer: str | None = None
) -> dict[str, Any]:
    """Build (``hybridnav slam build``'s defaults), score, time; the record for ``results/``. ``baselines``: also
    score the raw odometry and the same mapper without loop closure; ``peer`` ("karto"): also run yag-slam on
    the same log in the same run, at each of :data:`PEER_SETTINGS`, scored by the same evaluator."""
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
        "published": PUBLISHED_FR079 if "fr079" in os.path.basename(log) else PUBLISHED_INTEL,
    }
    if baselines:
        from hybridnav.slam.config import SlamConfig
        from hybridnav.slam.mapper import build_map

        no_loops = build_map(drive, SlamConfig(loop_search_distance_m=0.0))
        rec["baselines"] = {
            "odometry": score_relations(drive.times, drive.odom, rel).as_dict(),
            "without_loop_closure": score_relations(no_loops.scan_times, no_loops.scan_poses, rel).as_dict(),
        }
    if peer is not None:
        from hybridnav.slam.config import SlamConfig as _Cfg

        runs = [run_peer(log, rel, t, h, _Cfg().max_range_m) for t, h in PEER_SETTINGS]
        best = min(runs, key=lambda run: float(run["relations"]["trans_mean_m"]))
        rec["peer"] = {"name": "karto (yag-slam: OpenKarto's matcher + SPA, GPL-3.0)", "runs": runs, "best": best,
                       "ratio_error": s.trans_mean_m / best["relations"]["trans_mean_m"],
                       "ratio_time": st["wall_s"] / best["wall_s"]}  # fmt: skip
        for run in runs:
            q = run["relations"]
            print(f"  peer karto ({run['travel_m']} m / {run['heading_rad']} rad keyframes): translation "
                  f"{q['trans_mean_m']:.4f} +/- {q['trans_std_m']:.4f} m, rotation {q['rot_mean_deg']:.3f} deg, "
                  f"{run['wall_s']:.1f} s", file=sys.stderr)  # fmt: skip
    print(
        f"  {s.relations} relations: translation {s.trans_mean_m:.4f} +/- {s.trans_std_m:.4f} m, rotation "
        f"{s.rot_mean_deg:.3f} +/- {s.rot_std_deg:.3f} deg; {st['wall_s']:.1f} s for {st['drive_s']:.0f} s of drive "
        f"({st['real_time_factor']:.0f}x real time)",
        file=sys.stderr,
    )
    return rec
