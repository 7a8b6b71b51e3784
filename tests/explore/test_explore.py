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


def _room(tmp_path: pathlib.Path, name: str, w_m: float, h_m: float, box: bool = False) -> str:
    """A walled room as a map_server map (0.05 m cells); with ``box``, a sealed 0.6 m cell in its corner."""
    res = 0.05
    h, w = round(h_m / res), round(w_m / res)
    img = np.full((h, w), 254, dtype=np.uint8)
    img[:3], img[-3:], img[:, :3], img[:, -3:] = 0, 0, 0, 0
    if box:  # rows are top-down in the image: the box is at the map's lower left (x, y in [0.15, 0.9])
        img[h - 18 : h - 15, :18] = 0
        img[h - 18 :, 15:18] = 0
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
    world = _room(tmp_path, "hall", 16.0, 16.0)
    with pytest.raises(SlamInputError, match="nothing to map") as e:
        explore(world, None, 0, ExploreConfig(minutes=1, blind_s=3.0), start_pose=(8.0, 8.0, 0.0))
    assert "\n" not in str(e.value)


@needs_extra("slam")
def test_a_kidnapped_robot_ends_the_exploration_with_the_map_made_before() -> None:
    # kidnapped at 20 s, while frontiers are left (map2 is explored in about 30 s)
    res = explore("map2", None, 0, ExploreConfig(minutes=2, kidnap_at_s=20.0))
    rec = res.record
    assert "SLAM lost track" in rec["ended"] and not rec["complete"]
    assert rec["time_s"] < 30.0
    # the map holds only the scans before the kidnap, placed right: a consistent map, not a smeared one
    assert rec["scans"] <= 201 and rec["ate_m"] <= 0.05 and rec["map_match"]["precise"] >= 0.95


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
