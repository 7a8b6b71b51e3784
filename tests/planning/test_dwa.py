"""DWA: the compiled critics against the per-sample reference, the dynamic window, behaviour on maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav.planning.astar import AStarPlanner
from hybridnav.planning.costmap import Costmap, CostmapConfig
from hybridnav.planning.dwa import Body, DWAConfig, DWAPlanner, LocalMaps, dynamic_window, score_samples
from hybridnav.planning.reference import score_samples_reference
from hybridnav.robot import robot_profile
from hybridnav.types import LaserScan, Pose2D, Twist
from hybridnav.world.registry import load_map


def test_dynamic_window_respects_limits_and_holds_zero() -> None:
    cfg = DWAConfig()
    vs, ws = dynamic_window(cfg, 0.1, 0.0)
    assert vs.min() == pytest.approx(-0.15) and vs.max() == pytest.approx(0.22)
    assert ws.min() == pytest.approx(-0.32) and ws.max() == pytest.approx(0.32)
    assert 0.0 in vs and 0.0 in ws and len(vs) == 20 and len(ws) == 40


@pytest.mark.parametrize("seed", range(10))
def test_compiled_scoring_equals_the_reference(seed: int) -> None:
    """Seeds 4-9 score with the Limo's rectangle (its outline checked near obstacles, as Nav2 does); seeds 6 and 8
    start with the padded outline on a wall, and 8 and 9 keep the body's own outline off lethal cells while
    escaping."""
    rng = np.random.default_rng(seed if seed < 4 else 20 + seed)
    limo = robot_profile("limo").body
    polygon = limo.padded_polygon(0.05) if seed >= 4 else np.zeros((0, 2))
    cfg = (
        CostmapConfig(
            inscribed_radius_m=limo.inscribed_radius_m + 0.05, circumscribed_radius_m=limo.circumscribed_radius_m + 0.05
        )
        if seed >= 4
        else CostmapConfig()
    )
    cm = Costmap.from_world(load_map("map2"), cfg)
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    cm.update_from_scan(Pose2D(0.0, -1.8, 0.0), LaserScan(rng.uniform(0.5, 3.0, 90), angles, 0.12, 3.5))
    while True:
        start = rng.uniform(-2.0, 2.0, 2)
        goal = rng.uniform(-2.0, 2.0, 2)
        if cm.cost_at(np.array([start, goal])).max() < (200 if seed < 4 else 100) and np.hypot(*(goal - start)) > 1.0:
            res = AStarPlanner(goal_tolerance_m=0.3).plan(cm, tuple(start), tuple(goal))
            if res.path is not None:
                break
    dwa = DWAPlanner()
    pose = Pose2D(float(start[0]), float(start[1]), float(rng.uniform(-math.pi, math.pi)))
    path_map, goal_map, j0, i0, _ = dwa.prepare(pose, res.path.points, cm)
    vs, ws = dynamic_window(dwa.config, float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-2, 2)))
    forbid = (rng.random(4) < 0.2).astype(float) if seed < 4 else np.zeros(4)  # the footprint's seeds: all allowed
    start_inscribed = bool(seed % 2)  # the escape rule: both must treat it alike
    # two moving obstacles near the robot
    dyn = np.column_stack(
        [
            pose.x + rng.uniform(-1, 1, 2),
            pose.y + rng.uniform(-1, 1, 2),
            rng.uniform(-0.3, 0.3, (2, 2)),
            np.full(2, 0.17),
        ]
    )
    fast = np.empty(len(vs) * len(ws))
    maps = LocalMaps(cm.cost, *cm.origin[:2], cm.resolution, path_map, goal_map, j0, i0)
    own = limo.padded_polygon(0.035) if seed >= 8 else np.zeros((0, 2))
    hit = seed in (6, 8)  # (the wall test below has rollouts that the body's outline rejects)
    body = Body(polygon, cm.circumscribed_cost if len(polygon) else 253, start_inscribed, hit, own)
    score_samples(pose.x, pose.y, pose.theta, vs, ws, 15, 0.1, maps, body, dwa.weights(), forbid, dyn, fast)
    ref = score_samples_reference(
        pose, vs, ws, 15, 0.1, cm, path_map, goal_map, j0, i0, dwa.weights(), forbid, dyn, start_inscribed,
        polygon, cm.circumscribed_cost if len(polygon) else 253, hit, own if len(own) else None,
    )  # fmt: skip
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-9)
    assert (fast >= 0).sum() > 10
    assert int(np.argmin(np.where(fast >= 0, fast, np.inf))) == int(np.argmin(np.where(ref >= 0, ref, np.inf)))


def test_a_long_body_escaping_a_wall_does_not_turn_its_corner_into_it() -> None:
    """The Limo faces map1's wall 3.6 cm away: its padded outline is on the wall (escaping), its own is not. A turn
    on the spot swings a corner into the wall: allowed by the escape rule alone (the padded outline stays on the
    wall), rejected when the body's own outline is checked; the kernel and the reference agree either way."""
    limo = robot_profile("limo").body
    pad, own = limo.padded_polygon(0.05), limo.padded_polygon(0.035)
    cm = Costmap.from_world(
        load_map("map1"),
        CostmapConfig(
            inscribed_radius_m=limo.inscribed_radius_m + 0.05, circumscribed_radius_m=limo.circumscribed_radius_m + 0.05
        ),
    )
    pose = Pose2D(2.1525, 0.0, 0.0)  # its centre within the circumscribed cost: the outline is checked
    path = np.array([[pose.x, pose.y], [pose.x, 1.0]])  # the way on is to the left: turn first
    dwa = DWAPlanner(DWAConfig(footprint=tuple(map(tuple, pad))))
    path_map, goal_map, j0, i0, _ = dwa.prepare(pose, path, cm)
    vs, ws = np.array([0.0]), np.linspace(-2.0, 2.0, 21)
    maps = LocalMaps(cm.cost, *cm.origin[:2], cm.resolution, path_map, goal_map, j0, i0)
    valid = {}
    for name, body in (("escape only", np.zeros((0, 2))), ("body checked", own)):
        fast = np.empty(len(ws))
        b = Body(pad, cm.circumscribed_cost, False, True, body)
        score_samples(pose.x, pose.y, pose.theta, vs, ws, 15, 0.1, maps, b, dwa.weights(), np.zeros(4),
                      np.zeros((0, 5)), fast)  # fmt: skip
        ref = score_samples_reference(
            pose, vs, ws, 15, 0.1, cm, path_map, goal_map, j0, i0, dwa.weights(), np.zeros(4), np.zeros((0, 5)),
            False, pad, cm.circumscribed_cost, True, body if len(body) else None,
        )  # fmt: skip
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-9)
        valid[name] = fast >= 0
    # turns on the spot that the escape rule lets through (the padded outline stays on the wall all the way)
    escaping = valid["escape only"] & (np.abs(ws) > 0.5)
    assert escaping.sum() >= 4
    assert not valid["body checked"][escaping].any()  # none of them keeps the corner off the wall


def test_dwa_drives_along_a_free_path_and_turns_towards_it() -> None:
    cm = Costmap.from_world(load_map("map1"))
    path = np.array([[-1.0, 0.0], [1.5, 0.0]])
    dwa = DWAPlanner()
    cmd = dwa.command(Pose2D(-1.0, 0.0, 0.0), Twist(0.2, 0.0), path, cm).twist
    assert cmd is not None and cmd.v > 0.15 and abs(cmd.w) < 0.3
    cmd = dwa.command(Pose2D(-1.0, 0.0, math.pi / 2), Twist(0.0, 0.0), path, cm).twist
    assert cmd is not None and cmd.w < 0  # facing +y, the path is to the right: turn clockwise


def test_dwa_rejects_trajectories_into_obstacles() -> None:
    cm = Costmap.from_world(load_map("map1"))
    # facing the wall 0.2 m away at full speed: every forward rollout would end in the inscribed zone
    res = DWAPlanner().command(Pose2D(2.1, 0.0, 0.0), Twist(0.22, 0.0), np.array([[2.1, 0.0], [2.3, 0.0]]), cm)
    assert res.twist is None  # no admissible command: the planner stops rather than drive on
    valid = res.costs >= 0
    v_of = np.repeat(res.vs, len(res.ws))
    assert not np.any(valid & (v_of > 0.2))


def test_wavefront_equals_astar_distances() -> None:
    from hybridnav.planning.astar import GridAStar
    from hybridnav.planning.wavefront import UNREACHABLE, wavefront

    rng = np.random.default_rng(3)
    cost = np.where(rng.random((30, 40)) < 0.2, 254, 0).astype(np.uint8)
    cost[5, 5] = 0
    d = wavefront(cost, np.array([[5, 5]]), 0, 30, 0, 40)
    astar = GridAStar(cost_multiplier=0.0)
    for _ in range(60):
        j, i = int(rng.integers(0, 30)), int(rng.integers(0, 40))
        length, _, _ = astar.search(cost, (5, 5), (j, i))
        if cost[j, i] >= 253 or length < 0:
            assert d[j, i] >= UNREACHABLE
        else:
            assert d[j, i] == pytest.approx(length, abs=1e-9)


def test_the_sweep_wavefront_gives_dijkstras_floats_bit_for_bit() -> None:
    """The raster-sweep wavefront against the Dijkstra reference: the same float64 in every cell (not merely
    close: the DWA's scores, and so every recorded episode, depend on them), over random windows of walls,
    clutter, inscribed cells and many seeds, some on obstacles or outside the window."""
    from hybridnav.planning.reference import wavefront_dijkstra
    from hybridnav.planning.wavefront import wavefront

    rng = np.random.default_rng(0)
    for _ in range(300):
        h, w = (int(v) for v in rng.integers(20, 90, 2))
        cost = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(0, 12))):
            a, b = int(rng.integers(0, h)), int(rng.integers(0, w))
            cost[a : a + int(rng.integers(1, 25)), b : b + int(rng.integers(1, 6))] = 254
            cost[a : a + int(rng.integers(1, 6)), b : b + int(rng.integers(1, 25))] = 253
        cost[rng.random((h, w)) < rng.uniform(0, 0.3)] = 254
        cost[rng.random((h, w)) < 0.05] = 120  # costly but passable
        n = int(rng.integers(1, 30))
        seeds = np.stack([rng.integers(-3, h + 3, n), rng.integers(-3, w + 3, n)], 1).astype(np.int64)
        j0, i0 = (int(v) for v in rng.integers(0, 5, 2))
        j1, i1 = h - int(rng.integers(0, 5)), w - int(rng.integers(0, 5))
        inside = (seeds[:, 0] >= j0) & (seeds[:, 0] < j1) & (seeds[:, 1] >= i0) & (seeds[:, 1] < i1)
        seeds[~inside] = np.clip(seeds[~inside], 0, [h - 1, w - 1])  # the cost lookup needs cells on the map
        a = wavefront(cost, seeds, j0, j1, i0, i1)
        b = wavefront_dijkstra(cost, seeds, j0, j1, i0, i1)
        assert a.shape == b.shape and np.array_equal(a, b)


def test_dwa_checks_a_rectangle_where_a_circle_would_pass() -> None:
    """Turning in place beside a wall: the Limo's corners would sweep into it, a circle of its inscribed radius
    would not; the footprint-aware DWA refuses exactly the rotations the rectangle cannot make."""
    limo = robot_profile("limo").body
    pad = (
        0.5 * math.sqrt(2) * 0.05
    )  # half a cell's diagonal, as the classical navigator pads (costs are between centres)
    cm = Costmap.from_world(
        load_map("map1"),
        CostmapConfig(
            inscribed_radius_m=limo.inscribed_radius_m + pad, circumscribed_radius_m=limo.circumscribed_radius_m + pad
        ),
    )
    # map1's east wall's inner face is at x = 2.35: a centre 0.17 m from it, facing along it (+y)
    pose = Pose2D(2.35 - 0.17, 0.0, math.pi / 2)
    path = np.array([[pose.x, 0.0], [pose.x, 1.0]])
    fp = tuple((float(x), float(y)) for x, y in limo.padded_polygon(pad))
    cfg = DWAConfig(max_vel_theta_radps=2.5, acc_lim_theta_radps2=25.0, vth_samples=21)
    rect = DWAPlanner(DWAConfig(**{**cfg.__dict__, "footprint": fp})).command(pose, Twist(0.0, 0.0), path, cm)
    circ = DWAPlanner(cfg).command(pose, Twist(0.0, 0.0), path, cm)
    v_of = np.repeat(rect.vs, len(rect.ws))
    w_of = np.tile(rect.ws, len(rect.vs))
    spin = (np.abs(v_of) < 1e-9) & (np.abs(w_of) > 1.0)
    assert spin.any()
    assert np.all(circ.costs[spin] >= 0)  # the inscribed circle may spin there
    assert np.all(rect.costs[spin] < 0)  # the rectangle's corners would hit the wall
    assert rect.twist is not None  # yet it can drive on along the wall
