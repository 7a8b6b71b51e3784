"""SLAM that holds where the odometry slips and where two places look alike: the Freiburg 079 excerpt against its
benchmark relations, a false loop between two identical rooms rejected (and what happens when it is not), and the
map's doubts written to slam.json and said by ``slam build``."""

from __future__ import annotations

import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.geometry import between
from hybridnav.slam.closure import loop_job, search_loop
from hybridnav.slam.config import SlamConfig
from hybridnav.slam.logs import read_carmen
from hybridnav.slam.loops import doubt_summary
from hybridnav.slam.mapper import Mapper, build_map
from hybridnav.slam.metrics import absolute_trajectory_error, read_relations, score_relations

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "slam"


@needs_extra("slam")
def test_fr079_excerpt_holds_where_the_odometry_slips() -> None:
    """The excerpt's odometry is off by up to 1 m between keyframes: the wide search finds the scans' true poses,
    and without it the same defaults bend the map."""
    drive = read_carmen(DATA / "fr079_excerpt.log.xz")
    rel = read_relations(DATA / "fr079_excerpt.relations")
    r = build_map(drive)
    slam = score_relations(r.scan_times, r.scan_poses, rel)
    assert slam.relations == 99 and slam.missing == 0 and r.scan_poses.shape == (500, 3)
    assert slam.trans_mean_m < 0.05 and slam.rot_mean_deg < 0.8
    assert r.stats["wide_kept"] >= 1
    narrow = build_map(drive, SlamConfig(wide_search_half_angle_rad=0.0))
    worse = score_relations(narrow.scan_times, narrow.scan_poses, rel)
    assert worse.trans_mean_m > 2 * slam.trans_mean_m


@pytest.fixture(scope="module")
def twin_drive() -> object:
    from hybridnav.explore.drive import simulated_drive

    return simulated_drive(str(DATA / "twin_rooms.yaml"), seed=0, odometry_slip=0.1, spacing_m=0.6)


def _false_loop(sd: object, reject_sigmas: float, gnc: bool = True) -> tuple[Mapper, np.ndarray, float]:
    """Map the twin rooms, then put the loop search of a keyframe in the right room to the keyframes at the same
    place of the left room: the matcher takes one room for the other. Returns the mapper (the graph optimized
    after), the keyframes' true poses and the false loop's measured offset from the truth (m)."""
    drive, truth_all = sd.drive, sd.truth  # type: ignore[attr-defined]
    cfg = SlamConfig(max_range_m=drive.range_max, loop_reject_sigmas=reject_sigmas, loop_gnc=gnc)
    m = Mapper(cfg)
    build_map(drive, cfg, mapper=m)
    truth = truth_all[[kf.scan for kf in m.keyframes]]
    in_right = [k for k in range(len(m.keyframes)) if 4.6 < truth[k, 0] < 6.0 and 1.0 < truth[k, 1] < 2.2]
    k = in_right[len(in_right) // 2]
    twin = truth[k, :2] - (3.6, 0.0)
    near = [j for j in range(k) if math.hypot(*(truth[j, :2] - twin)) < 1.5]
    runs: list[list[int]] = [[]]
    for j in near:
        if runs[-1] and j != runs[-1][-1] + 1:
            runs.append([])
        runs[-1].append(j)
    chain = max(runs, key=len)
    job = loop_job(cfg, m.poses, m.adjacency, m.keyframes, k, [chain])
    assert job is not None
    found = search_loop(cfg, job, m.match)
    assert found.found is not None, "the matcher alone does not tell the rooms apart"
    j, z, coarse, fine = found.found
    assert coarse >= cfg.loop_min_response_coarse and fine >= cfg.loop_min_response_fine
    off = between(between(truth[j], truth[k]), z)
    m._apply_loop(found)
    m.flush_loops()
    m.optimize()
    return m, truth, math.hypot(off[0], off[1])


@needs_extra("slam")
def test_a_false_loop_between_twin_rooms_is_rejected_and_the_map_not_bent(twin_drive: object) -> None:
    m, truth, off = _false_loop(twin_drive, SlamConfig().loop_reject_sigmas)
    assert off > 3.0  # one room taken for the other, 3.6 m away
    rec = m.loop_records[-1]
    assert rec.status == "rejected" and rec.residual_m > 3.0
    assert absolute_trajectory_error(m.poses, truth) < 0.02
    doubt = doubt_summary(m)
    assert doubt["doubtful"] and doubt["loops_rejected"] >= 1
    x, y = m.poses[rec.j, :2]
    assert any(f"({x:.1f}, {y:.1f}) m" in w and "left out" in w for w in doubt["warnings"])


@needs_extra("slam")
def test_a_false_loop_the_online_check_let_through_is_overruled_by_the_back_end(twin_drive: object) -> None:
    # no residual test: the loop enters the graph and stays through iSAM2; GNC in the final optimization, with
    # the scan matches and the odometry as known inliers, weighs it out
    m, truth, off = _false_loop(twin_drive, 1e9)
    assert off > 3.0
    rec = m.loop_records[-1]
    assert rec.status == "downweighted" and rec.weight is not None and rec.weight < 0.5
    assert all(r.weight is not None and r.weight > 0.5 for r in m.loop_records if r.status == "kept")
    assert m.counts["loops_downweighted"] >= 1
    assert not any(c.kind == "loop" and (c.i, c.j) == (rec.i, rec.j) for c in m.graph.constraints)
    assert absolute_trajectory_error(m.poses, truth) < 0.02
    assert doubt_summary(m)["loops_rejected"] >= 1


@needs_extra("slam")
def test_without_the_checks_the_same_false_loop_bends_the_map_and_is_flagged(twin_drive: object) -> None:
    m, truth, _ = _false_loop(twin_drive, 1e9, gnc=False)
    assert m.loop_records[-1].status == "kept"
    assert absolute_trajectory_error(m.poses, truth) > 0.1
    doubt = doubt_summary(m)
    assert doubt["doubtful"] and doubt["largest_residual_m"] > 1.0
    assert any("strained" in w for w in doubt["warnings"])


@needs_extra("slam")
def test_slam_json_records_every_loop_and_the_doubts(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "fr"
    cmd = [sys.executable, "-m", "hybridnav.cli", "slam", "build", "--log", str(DATA / "fr079_excerpt.log.xz"),
           "--out", str(out)]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    stats = json.loads((out / "slam.json").read_text())
    doubt = stats["doubt"]
    keys = ("doubtful", "loops_rejected", "loops_on_a_ridge", "largest_residual_m", "weak_match_share",
            "wide_search_share")  # fmt: skip
    for key in keys:
        assert key in doubt, key
    assert len(stats["loops"]) >= stats["loop_closures"] >= 1
    for rec in stats["loops"]:
        assert rec["status"] in ("kept", "rejected", "downweighted", "rejected_final") and rec["fine"] >= 0.45
        assert rec["gnc_weight"] is None or 0.0 <= rec["gnc_weight"] <= 1.0
        assert rec["residual_m"] >= 0 and len(rec["at"]) == 2
    kept = [r for r in stats["loops"] if r["status"] == "kept"]
    assert doubt["largest_residual_m"] == pytest.approx(max(r["residual_m"] for r in kept), abs=1e-3)
    assert doubt["wide_search_share"] > 0  # the slipping odometry, said
    # the CLI says each warning on a line of its own
    assert p.stderr.count("warning:") == len(doubt["warnings"])


def test_the_degraded_copy_of_a_log_is_the_worse_robot_it_names(tmp_path: pathlib.Path) -> None:
    """bench/degrade_log.py: distances 5 % longer, 4 deg more turn per metre, half the beams, 3.5 m of range."""
    script = pathlib.Path(__file__).resolve().parents[2] / "bench" / "degrade_log.py"
    src = DATA / "intel_excerpt.log.xz"
    dst = tmp_path / "worse.log"
    cmd = [sys.executable, str(script), str(src), str(dst), "--scale", "0.05", "--turn-deg-per-m", "4",
           "--beam-stride", "2", "--max-range-m", "3.5"]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    a, b = read_carmen(src), read_carmen(dst)
    assert len(a) == len(b) and b.ranges.shape[1] == a.ranges.shape[1] // 2
    np.testing.assert_allclose(b.times, a.times)
    step_a = np.hypot(*np.diff(a.odom[:, :2], axis=0).T)
    step_b = np.hypot(*np.diff(b.odom[:, :2], axis=0).T)
    assert step_b.sum() == pytest.approx(1.05 * step_a.sum(), rel=1e-3)
    turn_a = np.angle(np.exp(1j * np.diff(a.odom[:, 2])))
    turn_b = np.angle(np.exp(1j * np.diff(b.odom[:, 2])))
    assert (turn_b - turn_a).sum() == pytest.approx(math.radians(4) * step_b.sum(), rel=1e-2)
    kept = b.ranges[np.isfinite(b.ranges)]
    assert kept[kept < b.range_max].max() <= 3.5
