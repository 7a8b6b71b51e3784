"""Polygon footprints: the exact distance kernel against shapely, the simulator's collisions, the profiles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point
from shapely.geometry import Polygon as SPolygon
from test_kernels import as_S, random_grid, random_scene

from hybridnav.config import ConfigError
from hybridnav.robot import (
    TURTLEBOT3_BURGER,
    BodyConfig,
    load_profile,
    profile_names,
    robot_differences,
    robot_profile,
    robot_summary,
)
from hybridnav.sim import clearance as C
from hybridnav.sim import footprint as F
from hybridnav.sim.arrays import StaticScene

LIMO = robot_profile("limo")


def walls_only(segs: np.ndarray, polys: np.ndarray | None = None) -> StaticScene:
    """A static scene of segments alone (and the polygons ``polys`` indexes among them)."""
    p = np.zeros((0, 2), dtype=np.int64) if polys is None else polys
    return StaticScene(np.zeros((0, 7)), np.zeros((0, 4)), segs, p, np.zeros((0, 0), np.uint8), np.zeros(6))


def random_footprint(rng: np.random.Generator) -> np.ndarray:
    """A star-shaped (possibly non-convex) polygon about the origin, counter-clockwise, in the robot frame."""
    n = int(rng.integers(3, 9))
    ang = np.sort(rng.uniform(0, 2 * math.pi, n))
    rad = rng.uniform(0.08, 0.4, n)
    return np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)


def posed(fp: np.ndarray, x: float, y: float, th: float) -> np.ndarray:
    V = np.empty_like(fp)
    F.pose_footprint(x, y, th, fp, V)
    return V


def shapely_distance(poly: SPolygon, solids: list, circles: list, segs: np.ndarray | None = None) -> float:
    best = math.inf
    for g in solids:
        best = min(best, float(poly.distance(g)))
    for cx, cy, r in circles:
        best = min(best, max(0.0, float(poly.distance(Point(cx, cy))) - r))
    if segs is not None:
        for s in segs:
            best = min(best, float(poly.distance(LineString([(s[0], s[1]), (s[2], s[3])]))))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_footprint_clearance_matches_shapely_on_random_scenes(seed: int) -> None:
    """Boxes, circles, polygons (as segments + interiors) and moving boxes/circles; random footprints and poses,
    inside, touching-close and far from the solids."""
    rng = np.random.default_rng(300 + seed)
    scene, solids, circles = random_scene(rng)
    S = as_S(scene)
    # a few moving obstacles as one env's drawn boxes and circles
    dyn_boxes, dyn_solids = [], []
    for _ in range(2):
        cx, cy = rng.uniform(-4, 4, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        hl, hw = rng.uniform(0.1, 0.4, 2)
        dyn_boxes.append([cx, cy, math.cos(yaw), math.sin(yaw), hl, hw, 2.0])
        c, s = math.cos(yaw), math.sin(yaw)
        dyn_solids.append(
            SPolygon(
                [(cx + c * u - s * v, cy + s * u + c * v) for u, v in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
            )
        )
    dyn_circles = [(*rng.uniform(-4, 4, 2), rng.uniform(0.1, 0.3))]
    dboxes = np.array(dyn_boxes)
    dcircles = np.array([[*c, 2.0] for c in dyn_circles])
    n_zero = n_pos = 0
    worst = 0.0
    for _ in range(150):
        fp = random_footprint(rng)
        x, y = rng.uniform(-5, 5, 2)
        th = rng.uniform(-math.pi, math.pi)
        V = posed(fp, x, y, th)
        ref = shapely_distance(SPolygon(V), solids + dyn_solids, circles + dyn_circles)
        got = F.footprint_clearance(V, 10.0, S, dboxes, dcircles)
        worst = max(worst, abs(got - ref))
        # the collision test (horizon 0): the same verdict, and never a positive gap above the true one
        fast = F.footprint_clearance(V, 0.0, S, dboxes, dcircles)
        assert (fast == 0.0) == (ref == 0.0) and fast <= max(ref, 1e-9) + 1e-12
        n_zero += ref == 0.0
        n_pos += ref > 0.0
        assert (got == 0.0) == (ref == 0.0), (got, ref)
    assert n_zero > 10 and n_pos > 30
    assert worst < 1e-9, worst


@pytest.mark.parametrize("seed", range(4))
def test_footprint_clearance_matches_shapely_on_grids(seed: int) -> None:
    rng = np.random.default_rng(400 + seed)
    occ, gmeta, union = random_grid(rng)
    S = StaticScene(np.zeros((0, 7)), np.zeros((0, 4)), np.zeros((0, 5)), np.zeros((0, 2), dtype=np.int64), occ, gmeta)
    none = (np.zeros((0, 7)), np.zeros((0, 4)))
    h, w = occ.shape
    res = gmeta[4]
    horizon = 0.5
    n_zero = n_pos = 0
    for _ in range(150):
        fp = random_footprint(rng)
        gx, gy = rng.uniform(-2, w + 2), rng.uniform(-2, h + 2)
        x = gmeta[0] + gmeta[2] * gx * res - gmeta[3] * gy * res
        y = gmeta[1] + gmeta[3] * gx * res + gmeta[2] * gy * res
        V = posed(fp, x, y, rng.uniform(-math.pi, math.pi))
        ref = float(SPolygon(V).distance(union)) if not union.is_empty else math.inf
        got = F.footprint_clearance(V, horizon, S, *none)
        if ref < horizon:
            assert abs(got - ref) < 1e-9, (got, ref)
        else:
            assert got >= horizon - 1e-9  # beyond the horizon: "at least that far"
        n_zero += ref == 0.0
        n_pos += 0.0 < ref < horizon
    assert n_zero > 5 and n_pos > 5


def test_segment_inside_footprint_and_footprint_inside_polygon_touch() -> None:
    fp = np.array([[0.2, 0.1], [-0.2, 0.1], [-0.2, -0.1], [0.2, -0.1]])
    V = posed(fp, 0.0, 0.0, 0.0)
    segs = np.array([[-0.05, 0.0, 0.05, 0.0, 1.0]])
    S = walls_only(segs)
    assert F.footprint_clearance(V, 1.0, S, np.zeros((0, 7)), np.zeros((0, 4))) == 0.0
    # a big square polygon around the footprint: inside it counts as overlapping
    sq = [(-2, -2), (2, -2), (2, 2), (-2, 2)]
    segs = np.array([[*sq[i], *sq[(i + 1) % 4], 1.0] for i in range(4)])
    S = walls_only(segs, np.array([[0, 4]]))
    assert F.footprint_clearance(V, 1.0, S, np.zeros((0, 7)), np.zeros((0, 4))) == 0.0


def test_a_rectangle_clips_a_corner_that_its_inscribed_circle_clears() -> None:
    """The Limo's rectangle at 45 degrees next to a wall: its inscribed circle is clear, its corner is not."""
    V = np.empty((4, 2))
    fp = LIMO.body.polygon
    wall = np.array([[-5.0, 0.15, 5.0, 0.15, 1.0]])  # a wall 0.15 m to the left of the centre
    S = walls_only(wall)
    nd = (np.zeros((0, 7)), np.zeros((0, 4)))
    straight = C.body_gap(0.0, 0.0, 0.0, 0.0, fp, V, 1.0, S, *nd)  # exact within the 1 m horizon
    turned = C.body_gap(0.0, 0.0, math.pi / 4, 0.0, fp, V, 1.0, S, *nd)
    assert abs(straight - (0.15 - 0.1075)) < 1e-12
    assert turned == 0.0 and C.body_hits(turned, fp)
    # horizon 0, the collision test the simulator runs: the same verdicts, farther solids skipped
    assert not C.body_hits(C.body_gap(0.0, 0.0, 0.0, 0.0, fp, V, 0.0, S, *nd), fp)
    assert C.body_hits(C.body_gap(0.0, 0.0, math.pi / 4, 0.0, fp, V, 0.0, S, *nd), fp)
    circle = C.body_gap(0.0, 0.0, 0.0, LIMO.body.inscribed_radius_m, np.zeros((0, 2)), V, 0.0, S, *nd)
    assert circle > 0.0 and not C.body_hits(circle, np.zeros((0, 2)))


def test_profiles_load_and_describe_their_robots() -> None:
    assert {"turtlebot3_burger", "limo"} <= set(profile_names())
    assert robot_profile("turtlebot3_burger") == TURTLEBOT3_BURGER
    assert LIMO.name == "limo"
    assert LIMO.body.inscribed_radius_m == pytest.approx(0.1075)
    assert LIMO.body.circumscribed_radius_m == pytest.approx(math.hypot(0.161, 0.1075))
    assert LIMO.lidar.mount_x_m == pytest.approx(0.103) and LIMO.lidar.max_range_m == 8.0
    assert robot_differences(robot_summary(TURTLEBOT3_BURGER), TURTLEBOT3_BURGER) == []
    diff = robot_differences(robot_summary(TURTLEBOT3_BURGER), LIMO)
    assert any(d.startswith("body.footprint") for d in diff) and any(d.startswith("lidar.max_range_m") for d in diff)


def test_profile_errors_name_the_key_and_the_fix(tmp_path) -> None:
    with pytest.raises(ConfigError, match="did you mean 'limo'"):
        load_profile("limoo")
    f = tmp_path / "mybot.yaml"
    f.write_text("robot: {footprnt: [[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1]]}\n")
    with pytest.raises(ConfigError, match="footprnt.*did you mean 'footprint'"):
        load_profile(str(f))
    f.write_text("robt: {}\n")
    with pytest.raises(ConfigError, match="did you mean 'robot'"):
        load_profile(str(f))
    f.write_text("robot: {footprint: [[0.1, 0.1], [-0.1, -0.1], [-0.1, 0.1], [0.1, -0.1]]}\n")
    with pytest.raises(ConfigError, match="cross"):
        load_profile(str(f))
    f.write_text("robot: {footprint: [[0.3, 0.1], [0.5, 0.1], [0.5, -0.1], [0.3, -0.1]]}\n")
    with pytest.raises(ConfigError, match="centre"):
        load_profile(str(f))
    f.write_text("robot: {footprint: [[0.2, 0.1], [-0.2, 0.1], [-0.2, -0.1], [0.2, .nan]]}\n")
    with pytest.raises(ConfigError, match="finite"):
        load_profile(str(f))
    f.write_text("robot: {footprint: [[0.2, 0.1], [-0.2, 0.1], [-0.2, -0.1], [0.2, -0.1]]}\nlidar: {mount_x_m: 0.1}\n")
    prof = load_profile(str(f))
    assert prof["robot"]["name"] == "mybot"
    with pytest.raises(ConfigError, match="centre"):
        BodyConfig(footprint=((0.2, 0.1), (-0.2, 0.1), (-0.2, -0.1)))  # the centre lies on its hypotenuse
