"""Map loaders and the built-in maps."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import yaml

from hybridnav.config import ConfigError
from hybridnav.sim import clearance, obstacles, rays
from hybridnav.sim.arrays import TargetShape
from hybridnav.sim.config import TargetConfig
from hybridnav.sim.scene import build_scene
from hybridnav.world.maps import MapError, load_movingai_map, load_ros_map, world_from_dict
from hybridnav.world.registry import available_maps, load_map

# free / occupied / unknown shares listed in tests/data/maps/SOURCE.md (computed there by an independent parser)
ROS_MAPS = {
    "turtlebot3_world/map.yaml": ((384, 384), 0.05, (-10.0, -10.0, 0.0), (5.4, 0.6, 94.1)),
    "aws_small_house/map.yaml": ((500, 500), 0.05, (-12.5, -12.5, 0.0), (25.2, 1.4, 73.4)),
    "willow_garage/willow-full-0.05.yaml": ((945, 1165), 0.05, (0.0, 0.0, 0.0), (49.9, 1.2, 48.9)),
    "nav2_depot/depot.yaml": ((307, 604), 0.05, (0.0, 0.0, 0.0), (96.8, 3.2, 0.0)),
    "nav2_warehouse/warehouse.yaml": ((1674, 1006), 0.03, (-15.1, -25.0, 0.0), (84.5, 1.8, 13.7)),
}


@pytest.mark.parametrize("rel", sorted(ROS_MAPS))
def test_every_real_ros_map_loads_with_map_server_semantics(test_data: pathlib.Path, rel: str) -> None:
    shape, res, origin, shares = ROS_MAPS[rel]
    g = load_ros_map(test_data / "maps" / rel)
    assert g.shape == shape
    assert g.resolution == pytest.approx(res)
    assert g.origin == pytest.approx(origin)
    free = 100 * np.mean(g.data == 0)
    occ = 100 * np.mean(g.data == 100)
    unk = 100 * np.mean(g.data == -1)
    assert (free, occ, unk) == pytest.approx(shares, abs=0.06)


def test_ros_map_rows_are_flipped_to_the_map_frame(tmp_path: pathlib.Path) -> None:
    # a 3x2 image: top-left pixel black (occupied) -> grid row 1 (top), column 0
    img = bytes([0, 254, 254, 254, 254, 205])
    (tmp_path / "m.pgm").write_bytes(b"P5\n# comment\n3 2\n255\n" + img)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\n")
    g = load_ros_map(tmp_path / "m.yaml")
    assert g.data.tolist() == [[0, 0, -1], [100, 0, 0]]
    assert g.extent() == (1.0, 2.0, 2.5, 3.0)
    (tmp_path / "n.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 1\n")
    # negate: p = v / 255, so 205 (unknown grey above) reads 0.80 > 0.65: occupied
    assert load_ros_map(tmp_path / "n.yaml").data.tolist() == [[100, 100, 100], [0, 100, 100]]


def test_broken_pgm_is_a_clear_error(tmp_path: pathlib.Path) -> None:
    (tmp_path / "m.pgm").write_bytes(b"P5\n10 10\n255\n" + bytes(50))
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="truncated"):
        load_ros_map(tmp_path / "m.yaml")
    (tmp_path / "m.pgm").write_bytes(b"GIF89a")
    with pytest.raises(MapError, match="not a PGM"):
        load_ros_map(tmp_path / "m.yaml")
    (tmp_path / "k.yaml").write_text("image: m.pgm\nresolutoin: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="did you mean 'resolution'"):
        load_ros_map(tmp_path / "k.yaml")
    (tmp_path / "o.yaml").write_text("image: m.pgm\nresolution: 0.05\n")
    with pytest.raises(MapError, match="missing required key 'origin'"):
        load_ros_map(tmp_path / "o.yaml")


def test_movingai_map_orientation_and_cells(test_data: pathlib.Path) -> None:
    path = test_data / "movingai" / "arena.map"
    lines = path.read_text().splitlines()
    rows = lines[4:]
    g = load_movingai_map(path)
    assert g.shape == (49, 49)
    h = g.shape[0]
    for y in (0, 11, 30, 48):
        for x in (0, 1, 20, 48):
            passable = rows[y][x] in ".GS"
            assert (g.data[h - 1 - y, x] == 0) == passable
    assert int(np.sum(g.data == 0)) == sum(r.count(".") for r in rows)
    world = load_map(str(path))
    assert world.grid is not None and world.bounds == (0.0, 0.0, 49.0, 49.0)


def test_unknown_world_key_names_close_matches() -> None:
    with pytest.raises(ConfigError, match="did you mean 'circles'"):
        world_from_dict({"name": "x", "bounds": [0, 0, 1, 1], "circels": []})
    with pytest.raises(ConfigError, match="did you mean 'radius'"):
        world_from_dict({"name": "x", "bounds": [0, 0, 1, 1], "circles": [{"center": [0, 0], "raduis": 1}]})
    with pytest.raises(MapError, match="unknown map 'mapp2'; did you mean 'map2'"):
        load_map("mapp2")


@pytest.mark.parametrize("name", available_maps())
def test_builtin_maps_build_and_every_spawn_cell_fits_the_robot(name: str) -> None:
    world = load_map(name)
    need = 0.105 + 0.05
    scene = build_scene(world, 0.105, TargetConfig(), 0.05, 0.17)
    cells, res = scene.spawn_cells, scene.spawn_res
    assert cells.shape[0] > 100
    S = scene.static()
    no_boxes, no_circles = np.zeros((0, 7)), np.zeros((0, 4))
    rng = np.random.default_rng(0)
    for x, y in cells[rng.choice(len(cells), size=min(300, len(cells)), replace=False)] + res / 2:
        assert clearance.clearance(x, y, need, S, no_boxes, no_circles) >= need - 1e-9, (x, y)
    x0, y0, x1, y1 = world.spawn_region or world.bounds
    assert np.all((cells >= np.array([x0, y0]) - 1e-9) & (cells + res <= np.array([x1, y1]) + 1e-9))


@pytest.mark.parametrize(
    ("name", "free_m2"), [("map1", (4.7 - 0.31) ** 2), ("map2", (4.7 - 0.31) ** 2 - 4 * math.pi * 0.305**2)]
)
def test_spawn_space_of_the_paper_maps_is_their_free_area(name: str, free_m2: float) -> None:
    # where a robot of radius 0.105 m with a 0.05 m margin can stand: the 4.7 m interior shrunk by 0.155 m on each
    # side, less (map2) four discs of 0.15 + 0.155 m around the cylinders
    scene = build_scene(load_map(name), 0.105, TargetConfig(), 0.05, 0.17)
    area = scene.spawn_cells.shape[0] * scene.spawn_res**2
    assert area == pytest.approx(free_m2, rel=0.03)


def fan(scene: object, x: float, y: float, angles: np.ndarray) -> np.ndarray:
    S = scene.static()  # type: ignore[attr-defined]
    d = np.empty(len(angles))
    m = np.empty(len(angles), dtype=np.int64)
    rays.cast_fan(
        x,
        y,
        np.cos(angles),
        np.sin(angles),
        math.inf,
        S,
        np.zeros((0, 7)),
        np.zeros((0, 4)),
        np.array([0.0, 0, 1, 0]),
        TargetShape(np.zeros((1, 5)), -1, 4),
        d,
        m,
    )
    return d


def test_paper_map_geometry() -> None:
    s1 = build_scene(load_map("map1"), 0.105, TargetConfig(), 0.05, 0.17)
    # the free interior is 4.7 m x 4.7 m around the origin: walls' inner faces at +-2.35 m
    d = fan(s1, 0.0, 0.0, np.array([0.0, math.pi / 2, math.pi, -math.pi / 2]))
    assert d == pytest.approx([2.35] * 4)
    s2 = build_scene(load_map("map2"), 0.105, TargetConfig(), 0.05, 0.17)
    d = fan(s2, 0.0, 0.0, np.array([math.pi / 4, 3 * math.pi / 4]))
    assert d == pytest.approx([math.sqrt(2) - 0.15] * 2)


def test_map3_cylinders_orbit_with_a_40_s_period() -> None:
    s3 = build_scene(load_map("map3"), 0.105, TargetConfig(), 0.05, 0.17)
    M = s3.moving()
    st = np.zeros((4, 3))
    obstacles.init_obstacles(np.uint64(1), 0, M, st)
    assert sorted(map(tuple, np.round(st[:, :2], 9))) == sorted([(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)])
    start = st.copy()
    obstacles.advance_obstacles(np.uint64(1), 0, 1, 10.0, 0.1, M, st)  # a quarter turn, counter-clockwise
    rot = np.array([[0, -1], [1, 0]])
    assert st[:, :2] == pytest.approx(start[:, :2] @ rot.T)
    obstacles.advance_obstacles(np.uint64(1), 0, 2, 40.0, 0.1, M, st)
    assert st[:, :2] == pytest.approx(start[:, :2])


def test_irsim_world_matches_the_peer_world(test_data: pathlib.Path) -> None:
    peer = yaml.safe_load((test_data / "peers" / "irsim_robot_world.yaml").read_text())
    ours = load_map("irsim_world")
    assert ours.bounds == (0.0, 0.0, float(peer["world"]["width"]), float(peer["world"]["height"]))
    statics = [o for o in peer["obstacle"] if o.get("kinematics", {}).get("name") == "static"]
    circles = [o for o in statics if o["shape"]["name"] == "circle"]
    rects = [o for o in statics if o["shape"]["name"] == "rectangle"]
    assert [(c.center, c.radius) for c in ours.circles] == [
        ((o["state"][0], o["state"][1]), o["shape"]["radius"]) for o in circles
    ]
    assert [(b.center, b.size, b.yaw) for b in ours.boxes] == [
        ((o["state"][0], o["state"][1]), (o["shape"]["length"], o["shape"]["width"]), o["state"][2]) for o in rects
    ]
    wander = [o for o in peer["obstacle"] if o.get("behavior", {}).get("wander")]
    assert len(ours.moving) == sum(o["number"] for o in wander)
    assert all(m.motion.type == "random_walk" and m.motion.speed_mps == 0.2 for m in ours.moving)
    lidar = peer["robot"][0]["sensors"][0]
    assert ours.env_defaults["lidar"]["beams"] == lidar["number"]
    assert ours.env_defaults["lidar"]["max_range_m"] == lidar["range_max"]
    assert ours.env_defaults["robot"]["radius_m"] == peer["robot"][0]["shape"]["radius"]


def test_real_maps_spawn_inside_the_building() -> None:
    world = load_map("turtlebot3_world")
    scene = build_scene(world, 0.105, TargetConfig(), 0.05, 0.17)
    # the largest free component is the arena: inside the known area, which spans about 5.7 x 5.25 m
    xs, ys = scene.spawn_cells[:, 0], scene.spawn_cells[:, 1]
    assert xs.min() > -3.0 and xs.max() < 2.8 and ys.min() > -2.7 and ys.max() < 2.65
