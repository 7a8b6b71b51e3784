"""SLAM end to end, on data with known answers: the Intel excerpt against the benchmark's relations, simulated
drives against the simulator's true poses and world; the command line, continuing a map, Ctrl-C."""

from __future__ import annotations

import copy
import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from extras_skip import require_extra

require_extra("slam", "gtsam")

from hybridnav.explore.drive import simulated_drive, truth_from_bag, write_drive_bag
from hybridnav.explore.score import score_sim
from hybridnav.slam.build import run_build
from hybridnav.slam.config import SlamConfig
from hybridnav.slam.logs import SlamInputError, read_bag, read_carmen
from hybridnav.slam.mapper import build_map
from hybridnav.slam.metrics import absolute_trajectory_error, read_relations, score_relations

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "slam"


@pytest.fixture(scope="module")
def map2_drive() -> object:
    return simulated_drive("map2", seed=0)


def test_intel_excerpt_beats_odometry_and_closes_loops(tmp_path: pathlib.Path) -> None:
    drive = read_carmen(DATA / "intel_excerpt.log.xz")
    rel = read_relations(DATA / "intel_excerpt.relations")
    r = build_map(drive)
    slam = score_relations(r.scan_times, r.scan_poses, rel)
    odom = score_relations(drive.times, drive.odom, rel)
    assert slam.relations == 115 and slam.missing == 0
    assert slam.rot_mean_deg < 0.5 * odom.rot_mean_deg and slam.rot_mean_deg < 0.6
    assert slam.trans_mean_m < 0.03
    assert r.stats["loop_closures"] >= 2 and r.scan_poses.shape == (800, 3)


def test_a_simulated_drive_through_a_bag_maps_the_world(map2_drive: object, tmp_path: pathlib.Path) -> None:
    """map2 with the Burger's LDS-01 (noise 1 cm), odometry with 5 % slip, written as `ros2 record` would: the
    trajectory within 5 cm of the truth (better than odometry) and >= 95 % of the world's seen surfaces mapped."""
    sd = map2_drive
    bag = write_drive_bag(sd, tmp_path / "drive")  # type: ignore[arg-type]
    drive = read_bag(bag)
    assert len(drive) == len(sd.drive)  # type: ignore[attr-defined]
    _, truth = truth_from_bag(bag)
    r = build_map(drive, SlamConfig(max_range_m=drive.range_max))
    ate = absolute_trajectory_error(r.scan_poses, truth)
    assert ate < 0.05 and ate < absolute_trajectory_error(drive.odom, truth)
    score = score_sim(r, sd)
    assert score["surface_matched"] >= 0.95 and score["built_matched"] >= 0.9


def test_slam_build_writes_a_map_the_navigator_loads(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "map"
    cmd = [sys.executable, "-m", "hybridnav.cli", "slam", "build", "--log", str(DATA / "intel_excerpt.log.xz"),
           "--out", str(out)]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "loop closures" in p.stderr and "ETA" in p.stderr
    for name in ("map.yaml", "map.pgm", "map.png", "poses.txt", "slam.json", "graph.json", "graph.npz"):
        assert (out / name).is_file(), name
    stats = json.loads((out / "slam.json").read_text())
    assert stats["scans_used"] == 800 and stats["keyframes"] > 20 and stats["real_time_factor"] > 1
    assert len((out / "poses.txt").read_text().splitlines()) == 800
    from hybridnav.planning.astar import AStarPlanner
    from hybridnav.planning.costmap import Costmap
    from hybridnav.world.maps import grid_world, load_ros_map

    grid = load_ros_map(out / "map.yaml")
    assert grid.data.shape[0] > 50 and (grid.data == 0).mean() > 0.1
    world = grid_world(grid, "built")
    cm = Costmap.from_world(world)
    poses = np.loadtxt(out / "poses.txt")
    plan = AStarPlanner(goal_tolerance_m=0.3).plan(cm, tuple(poses[0, 1:3]), tuple(poses[-1, 1:3]))
    assert plan.ok, plan.reason
    e = subprocess.run([sys.executable, "-m", "hybridnav.cli", "slam", "eval", "--poses", str(out / "poses.txt"),
                        "--relations", str(DATA / "intel_excerpt.relations"), "--json", str(tmp_path / "e.json")],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert e.returncode == 0 and "115 relations scored" in e.stdout
    assert json.loads((tmp_path / "e.json").read_text())["relations"] == 115


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--log", "missing.log"], "missing.log: no such file"),
        (["--bag", "missing_bag"], "missing_bag: no such bag"),
        ([], "give the drive"),
        (["--log", "x", "--bag", "y"], "not allowed with argument"),
    ],
)
def test_slam_build_bad_input_is_one_line(tmp_path: pathlib.Path, args: list[str], says: str) -> None:
    p = subprocess.run([sys.executable, "-m", "hybridnav.cli", "slam", "build", *args, "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)  # fmt: skip
    assert p.returncode == 2 and says in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not (tmp_path / "o" / "map.yaml").exists()


def test_a_second_drive_continues_the_map(map2_drive: object, tmp_path: pathlib.Path) -> None:
    """The drive split in two: the second half, with the first half's map, is placed by a global search and keeps
    the truth as well as one drive does; the graph holds both drives' keyframes."""
    from hybridnav.slam.output import write_result

    sd = map2_drive
    d = sd.drive  # type: ignore[attr-defined]
    half = len(d) // 2
    cfg = SlamConfig(max_range_m=d.range_max)
    first = build_map(d.slice(0, half), cfg)
    write_result(first, tmp_path / "m1")
    from hybridnav.slam.build import place_drive
    from hybridnav.slam.store import load_mapper

    mapper = load_mapper(tmp_path / "m1")
    assert len(mapper.keyframes) == len(first.keyframes)
    np.testing.assert_allclose(mapper.poses, first.poses, atol=1e-6)
    second_drive = d.slice(half, len(d))
    truth = sd.truth  # type: ignore[attr-defined]
    # without a hint: the right place, or an error saying another place fits as well (map2 is nearly symmetric)
    try:
        start = place_drive(mapper, second_drive)
        assert np.hypot(*(start[:2] - truth[half, :2])) < 0.05
    except SlamInputError as e:
        assert "about as well" in str(e) and "--initial-pose" in str(e)
    # a hint 0.3 m and 0.1 rad off: found to within centimetres
    hint = truth[half] + np.array([0.3, -0.2, 0.1])
    start = place_drive(mapper, second_drive, hint)
    assert np.hypot(*(start[:2] - truth[half, :2])) < 0.03 and abs(start[2] - truth[half, 2]) < 0.02
    second = build_map(second_drive, mapper=mapper, start=start)
    assert {kf.drive for kf in second.keyframes} == {0, 1}
    both = np.concatenate((first.scan_poses, second.scan_poses))
    assert absolute_trajectory_error(both, truth) < 0.05
    # the same through the files: the second half as a bag, `slam build --continue`
    half2 = copy.copy(sd)
    half2.drive, half2.truth = second_drive, truth[half:]  # type: ignore[attr-defined]
    bag = write_drive_bag(half2, tmp_path / "half2")  # type: ignore[arg-type]
    r2 = run_build(bag, tmp_path / "m2", continue_from=tmp_path / "m1", initial_pose=tuple(hint), kind="bag")
    assert absolute_trajectory_error(np.concatenate((first.scan_poses, r2.scan_poses)), truth) < 0.05
    g = json.loads((tmp_path / "m2" / "graph.json").read_text())
    assert len(g["keyframes"]) == len(second.keyframes) and {k["drive"] for k in g["keyframes"]} == {0, 1}


def test_ctrl_c_finishes_with_the_scans_read(map2_drive: object, tmp_path: pathlib.Path) -> None:
    d = map2_drive.drive  # type: ignore[attr-defined]
    calls = []

    def progress(p: dict[str, object]) -> None:
        calls.append(p)
        if len(calls) == 2:
            raise KeyboardInterrupt

    r = build_map(d, SlamConfig(max_range_m=d.range_max), progress, report_s=0.0)
    assert r.stats["interrupted"] and 0 < r.stats["scans_used"] < len(d)
    assert r.scan_poses.shape == (r.stats["scans_used"], 3) and np.isfinite(r.scan_poses).all()
    assert math.isfinite(r.stats["wall_s"])
