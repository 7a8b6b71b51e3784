"""Frontier exploration: frontiers on hand-made grids against known answers, a whole exploration of map2 scored
against the simulator's truth, the faults (boxed in, a blind LiDAR, a kidnapped robot) and the command."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.explore.config import ExploreConfig
from hybridnav.explore.explorer import explore
from hybridnav.explore.frontiers import find_frontiers, live_classes, passable_seed
from hybridnav.explore.outputs import write_explore
from hybridnav.planning.costmap import INSCRIBED, LETHAL
from hybridnav.slam.logs import SlamInputError


def _grid(h: int = 20, w: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A grid with known free cells on the left, walled on three sides, and never-observed ones from column 15
    (a grid's edge is a frontier too: beyond it nothing was seen): (cost, free, unknown)."""
    free = np.zeros((h, w), bool)
    free[1:-1, 1:15] = True
    unknown = np.zeros((h, w), bool)
    unknown[:, 15:] = True
    cost = np.where(free | unknown, 0, LETHAL).astype(np.uint8)
    return cost, free, unknown


def test_live_classes_split_never_observed_free_and_occupied() -> None:
    p = np.array([[np.nan, 0.1, 0.49], [0.5, 0.9, np.nan]])
    free, occ, unknown = live_classes(p)
    np.testing.assert_array_equal(unknown, [[True, False, False], [False, False, True]])
    np.testing.assert_array_equal(free, [[False, True, True], [False, False, False]])
    np.testing.assert_array_equal(occ, [[False, False, False], [True, True, False]])


def test_the_nearest_frontier_cell_by_the_wavefront_is_the_goal() -> None:
    cost, free, unknown = _grid()
    fr = find_frontiers(cost, free, unknown, (10, 2), 0.05, 5)
    assert len(fr) == 1
    f = fr[0]
    assert sorted(map(tuple, f.cells.tolist())) == [(r, 14) for r in range(1, 19)]
    assert f.goal == (10, 14) and f.distance_m == pytest.approx(12 * 0.05)
    # excluded cells (a frontier given up on) are never the goal: the next nearest is one row away (diagonal step)
    excluded = np.zeros_like(free)
    excluded[10, 14] = True
    g = find_frontiers(cost, free, unknown, (10, 2), 0.05, 5, excluded=excluded)[0]
    assert g.goal in ((9, 14), (11, 14)) and g.distance_m == pytest.approx((11 + math.sqrt(2)) * 0.05)


def test_frontiers_behind_walls_small_ones_and_ones_against_walls() -> None:
    cost, free, unknown = _grid()
    cost[:, 8] = LETHAL  # a wall the robot cannot pass: the frontier beyond it is unreachable
    assert find_frontiers(cost, free, unknown, (10, 2), 0.05, 5) == []
    cost[:, 8] = 0
    # two clusters: rows 1-9 and rows 12-18 (rows 10-11 of the last free column are known obstacles now)
    free[10:12, 14] = False
    fr = find_frontiers(cost, free, unknown, (2, 2), 0.05, 5)
    assert [f.goal for f in fr] == [(2, 14), (12, 14)]  # nearest first
    assert fr[0].distance_m < fr[1].distance_m
    # a cluster smaller than min_cells is noise
    assert len(find_frontiers(cost, free, unknown, (2, 2), 0.05, 10)) == 0
    # a goal clear of walls is preferred where the cluster has one
    cost[0:4, 14] = 200
    assert find_frontiers(cost, free, unknown, (2, 2), 0.05, 5)[0].goal == (4, 14)
    # the robot's own cell in a wall's inscribed zone: the nearest passable one seeds the search
    cost[2, 2] = INSCRIBED
    assert passable_seed(cost, (2, 2), 3) in ((1, 2), (3, 2), (2, 1), (2, 3))


def _room(
    tmp_path: pathlib.Path,
    name: str,
    w_m: float,
    h_m: float,
    box: bool = False,
    furniture: bool = False,
    solids: tuple[tuple[float, float, float, float], ...] = (),
) -> str:
    """A walled room as a map_server map (0.05 m cells); with ``box``, a sealed 0.6 m cell in its corner; with
    ``furniture``, a wall half across and three boxes, placed so that no turn or mirror of the room looks alike
    (a kidnapped robot can be found on its map only where the map says where); ``solids``: more boxes (x0, y0,
    x1, y1; m)."""
    res = 0.05
    h, w = round(h_m / res), round(w_m / res)
    img = np.full((h, w), 254, dtype=np.uint8)
    img[:3], img[-3:], img[:, :3], img[:, -3:] = 0, 0, 0, 0
    if box:  # rows are top-down in the image: the box is at the map's lower left (x, y in [0.15, 0.9])
        img[h - 18 : h - 15, :18] = 0
        img[h - 18 :, 15:18] = 0
    if furniture:  # cells of (x, y) in m: column x / 0.05, row (h_m - y) / 0.05
        solids = ((2.0, 0.0, 2.15, 1.7), (4.0, 2.6, 4.6, 2.9), (0.8, 3.0, 1.1, 3.3), (3.2, 0.5, 3.5, 0.7), *solids)
    for x0, y0, x1, y1 in solids:
        img[round((h_m - y1) / res) : round((h_m - y0) / res), round(x0 / res) : round(x1 / res)] = 0
    (tmp_path / f"{name}.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.tobytes())
    (tmp_path / f"{name}.yaml").write_text(f"image: {name}.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
    return str(tmp_path / f"{name}.yaml")


@needs_extra("slam")
def test_exploring_map2_maps_it_and_writes_the_session(tmp_path: pathlib.Path) -> None:
    seen: list[dict] = []
    res = explore("map2", None, 0, ExploreConfig(minutes=3), progress=seen.append, report_s=0.0)
    rec = res.record
    assert rec["complete"] and rec["ended"].startswith("explored")
    # scored against the simulator's truth, with the start pose as the one transform (no fitting)
    assert rec["mapped_share"] >= 0.95 and rec["ate_m"] <= 0.05
    assert rec["map_match"]["complete"] >= 0.9 and rec["map_match"]["precise"] >= 0.9
    curve = np.asarray(rec["mapped_share_curve"])
    assert curve[-1, 1] == pytest.approx(rec["mapped_share"], abs=1e-4) and curve[0, 1] < 0.9
    assert np.all(np.diff(curve[:, 0]) >= 0)
    assert rec["distance_m"] > 1.0 and rec["goals"] >= 2
    assert any("mapped_share" in p for p in seen)
    out = write_explore(res, tmp_path / "x")
    for f in ("map.yaml", "map.pgm", "explore.json", "explore.gif", "explore.png", "poses.txt"):
        assert (out / f).is_file(), f
    assert (out / "session" / "metadata.yaml").is_file()
    assert json.loads((out / "explore.json").read_text())["mapped_share"] == rec["mapped_share"]
    # the map written is the one navigation can load
    from hybridnav.world.maps import load_ros_map

    grid = load_ros_map(out / "map.yaml")
    assert grid.resolution == pytest.approx(0.05) and (grid.data == 0).sum() > 1000


@needs_extra("slam")
def test_a_boxed_in_robot_ends_with_a_message_and_the_map_of_its_box(tmp_path: pathlib.Path) -> None:
    world = _room(tmp_path, "boxed", 4.0, 3.0, box=True)
    res = explore(world, None, 0, ExploreConfig(minutes=1), start_pose=(0.5, 0.5, 0.3))
    assert "boxed in" in res.record["ended"] and not res.record["complete"]
    assert res.record["distance_m"] < 0.05  # it turned on the spot and found nowhere to go
    write_explore(res, tmp_path / "out", session=False)
    assert (tmp_path / "out" / "map.yaml").is_file()


def test_a_robot_put_down_in_a_wall_is_a_config_error(tmp_path: pathlib.Path) -> None:
    from hybridnav.config import ConfigError

    with pytest.raises(ConfigError, match="put the robot down on free floor"):
        explore(_room(tmp_path, "room", 4.0, 3.0), None, 0, ExploreConfig(minutes=1), start_pose=(0.05, 0.05, 0.0))


@needs_extra("slam")
def test_a_lidar_that_sees_nothing_is_a_clear_error(tmp_path: pathlib.Path) -> None:
    # where rays without a return map nothing, a hall wider than the LiDAR's reach has nothing to map
    world = _room(tmp_path, "hall", 16.0, 16.0)
    cfg = ExploreConfig(minutes=1, blind_s=3.0, missing_ray_fraction=0.0)
    with pytest.raises(SlamInputError, match="nothing to map") as e:
        explore(world, None, 0, cfg, start_pose=(8.0, 8.0, 0.0))
    assert "\n" not in str(e.value)


@needs_extra("slam")
def test_an_open_hall_beyond_a_short_lidar_is_explored_from_its_empty_rays(tmp_path: pathlib.Path) -> None:
    # the Burger's LDS-01 reaches 3.5 m: in a 12 m x 12 m hall with a few pillars it sees no wall from the middle,
    # and between the pillars often fewer returns than a match needs; its empty rays map free space, so the open
    # hall has frontiers, the odometry carries the pose where nothing returns, and it maps the hall to the walls
    pillars = (
        (3.0, 3.5, 3.3, 3.8),
        (8.2, 3.0, 8.5, 3.3),
        (5.5, 7.0, 5.8, 7.3),
        (9.0, 8.6, 9.3, 8.9),
        (2.5, 9.0, 2.8, 9.3),
    )
    world = _room(tmp_path, "hall", 12.0, 12.0, solids=pillars)
    res = explore(world, None, 0, ExploreConfig(minutes=10), start_pose=(6.0, 5.2, 0.0))
    rec = res.record
    assert rec["complete"] and rec["returned_home"], rec["ended"]
    # one pillar in sight pins the position, not the heading: the map can come out turned as a whole by the
    # heading the odometry had then (ate_m, against the start pose, says by how much), but not bent
    assert rec["mapped_share"] >= 0.9 and rec["ate_aligned_m"] <= 0.05
    assert rec["reversed_m"] == 0.0 and rec["collisions"] == 0


@needs_extra("slam")
def test_a_kidnapped_robot_is_found_on_its_map_and_explores_on(tmp_path: pathlib.Path) -> None:
    world = _room(tmp_path, "furnished", 6.0, 4.0, furniture=True)
    res = explore(world, None, 0, ExploreConfig(minutes=3, kidnap_at_s=15.0), start_pose=(1.0, 1.0, 0.0))
    rec = res.record
    # it lost track, stopped, found itself by searching its whole map, and went on to the end and back home
    assert rec["lost_track"] >= 1 and rec["relocalized"] >= 1, rec["events"]
    assert rec["complete"] and rec["returned_home"], rec["ended"]
    assert any(r["accepted"] for r in res.slam.stats["relocalizations"])
    # one map, placed right across the kidnap: not a smeared one, not two
    assert rec["ate_m"] <= 0.05 and rec["map_match"]["precise"] >= 0.95 and rec["mapped_share"] >= 0.95
    assert rec["reversed_m"] == 0.0


@needs_extra("slam")
def test_a_kidnap_in_a_room_that_looks_the_same_turned_ends_with_the_map_made_before() -> None:
    # map2 looks the same turned by half a turn: a kidnapped robot cannot tell which of the two places it is in,
    # and the search says so ("ambiguous") instead of picking one; lost for lost_timeout_s, it ends
    cfg = ExploreConfig(minutes=2, kidnap_at_s=20.0, never_reverse=False, lost_timeout_s=10.0)
    res = explore("map2", None, 0, cfg)
    rec = res.record
    assert "SLAM lost track" in rec["ended"] and not rec["complete"] and rec["relocalized"] == 0
    assert all("ambiguous" in r["why"] for r in res.slam.stats["relocalizations"])
    # the map holds only the scans before the kidnap, placed right: a consistent map, not a smeared one
    assert rec["scans"] <= 210 and rec["ate_m"] <= 0.05 and rec["map_match"]["precise"] >= 0.95


def test_a_lidar_that_reaches_no_farther_than_the_body_is_a_config_error(tmp_path: pathlib.Path) -> None:
    from hybridnav.config import ConfigError
    from hybridnav.robot import profile_dir

    profile = tmp_path / "short.yaml"
    text = (profile_dir() / "turtlebot3_burger.yaml").read_text()
    assert "max_range_m: 3.5" in text and "min_range_m: 0.12" in text
    profile.write_text(
        text.replace("max_range_m: 3.5", "max_range_m: 0.1").replace("min_range_m: 0.12", "min_range_m: 0.05")
    )
    with pytest.raises(ConfigError, match="no farther than its body") as e:
        explore("map2", str(profile), 0, ExploreConfig(minutes=1))
    assert "\n" not in str(e.value)


@needs_extra("slam")
def test_ctrl_c_during_an_explore_writes_the_map_so_far(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from hybridnav.explore import explorer

    calls = {"n": 0}
    real = explorer._Explorer._drive

    def drive_then_ctrl_c(self: object, ranges: np.ndarray, est: np.ndarray) -> str | None:
        calls["n"] += 1
        if calls["n"] == 150:  # 15 simulated seconds in
            raise KeyboardInterrupt
        return real(self, ranges, est)  # type: ignore[arg-type]

    monkeypatch.setattr(explorer._Explorer, "_drive", drive_then_ctrl_c)
    res = explore("map2", None, 0, ExploreConfig(minutes=2))
    rec = res.record
    assert rec["interrupted"] and rec["ended"].startswith("interrupted") and not rec["complete"]
    assert rec["time_s"] == pytest.approx(14.9, abs=0.15) and rec["mapped_share"] > 0.3
    out = write_explore(res, tmp_path / "x", session=False)
    assert (out / "map.yaml").is_file() and json.loads((out / "explore.json").read_text())["interrupted"]


@needs_extra("slam")
def test_the_explore_command(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hybridnav.cli import main

    out = tmp_path / "e"
    assert main(["explore", "--map", "map2", "--minutes", "0.2", "--out", str(out), "--no-session"]) == 0
    rec = json.loads((out / "explore.json").read_text())
    assert rec["ended"].startswith("time limit") and rec["time_s"] == pytest.approx(12.0, abs=0.2)
    assert "of the free area mapped" in capsys.readouterr().err
    assert main(["explore", "--map", "no_such_world", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no_such_world" in err and "Traceback" not in err
