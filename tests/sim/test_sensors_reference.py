"""The env's LiDAR and camera against slow exact references built independently with shapely."""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point
from shapely.geometry import Polygon as SPolygon

from hybridnav.envs.nav import NavEnv


def box_poly(cx: float, cy: float, c: float, s: float, hl: float, hw: float) -> SPolygon:
    return SPolygon(
        [(cx + c * lx - s * ly, cy + s * lx + c * ly) for lx, ly in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
    )


def first_hit(ox: float, oy: float, a: float, geoms: list, far: float = 20.0) -> float:
    ray = LineString([(ox, oy), (ox + far * math.cos(a), oy + far * math.sin(a))])
    best = math.inf
    for g in geoms:
        inter = ray.intersection(g)
        if not inter.is_empty:
            best = min(best, float(shapely.distance(Point(ox, oy), inter)))
    return best


def circle_hit(ox: float, oy: float, a: float, cx: float, cy: float, r: float) -> float:
    dx, dy = math.cos(a), math.sin(a)
    s = (cx - ox) * dx + (cy - oy) * dy
    h = math.hypot(cx - (ox + s * dx), cy - (oy + s * dy))
    if s < 0 or h > r:
        return math.inf
    return s - math.sqrt(r * r - h * h)


def scene_geoms(env: NavEnv) -> tuple[list, list]:
    sim = env.sim
    polys = [box_poly(*b[:6]) for b in sim.scene.boxes]
    polys += [box_poly(*b[:6]) for b in sim.dboxes[0]]
    circles = [tuple(c[:3]) for c in sim.scene.circles] + [tuple(c[:3]) for c in sim.dcircles[0]]
    return polys, circles


def test_env_lidar_matches_reference_with_moving_obstacles_and_target() -> None:
    env = NavEnv(map="map3", lidar={"beams": 90, "fov_deg": 270.0, "max_range_m": 3.5})
    rng = np.random.default_rng(0)
    checked = 0
    for ep in range(8):
        env.reset(seed=ep)
        for _ in range(int(rng.integers(5, 40))):
            _, _, te, tr, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            if te or tr:
                break
        if te or tr:
            continue
        sim = env.sim
        x, y, th = sim.poses[0]
        polys, circles = scene_geoms(env)
        tg = sim.tgt[0]
        tier = sim.scene.t_tiers[0]
        polys.append(box_poly(tg[0], tg[1], tg[2], tg[3], tier[1], tier[2]))  # the LiDAR sees the 0.3 m box
        for j, a in enumerate(sim.angles):
            ref = first_hit(x, y, th + a, polys)
            for c in circles:
                ref = min(ref, circle_hit(x, y, th + a, *c))
            got = sim.scans[0, j]
            if ref > 3.5 or ref < 0.12:
                assert math.isinf(got)
            else:
                assert abs(got - ref) < 1e-6
                checked += 1
    assert checked > 300


def test_env_camera_target_columns_match_reference() -> None:
    env = NavEnv(map="map2")
    cam = env.config.camera
    w, h = cam.width, cam.height
    f = (w / 2) / math.tan(math.radians(cam.hfov_deg) / 2)
    rng = np.random.default_rng(1)
    visible = 0
    for k in range(40):
        start = (float(rng.uniform(-2.2, 2.2)), float(rng.uniform(-2.2, 2.2)), 0.0)
        goal = (float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)))
        try:
            env.reset(seed=k, options={"start": start, "goal": goal})
        except ValueError:
            continue
        sim = env.sim
        x, y, _ = sim.poses[0]
        th = math.atan2(goal[1] - y, goal[0] - x) + float(rng.uniform(-0.6, 0.6))
        _, info = env.reset(seed=k, options={"start": (x, y, th), "goal": goal})
        polys, circles = scene_geoms(env)
        tg = sim.tgt[0]
        tier = sim.scene.t_tiers[0]
        target = box_poly(tg[0], tg[1], tg[2], tg[3], tier[1], tier[2])
        cols = []
        for c in range(w):
            phi = math.atan((w / 2 - (c + 0.5)) / f)
            occ = first_hit(x, y, th + phi, polys)
            for cc in circles:
                occ = min(occ, circle_hit(x, y, th + phi, *cc))
            d = first_hit(x, y, th + phi, [target])
            if d < occ:
                z = d * math.cos(phi)
                # rows whose centres see heights 0 .. 0.3 m at depth z from a camera 0.12 m up
                top = h / 2 - (0.3 - 0.12) * f / z
                bottom = h / 2 + 0.12 * f / z
                if math.floor(min(bottom, h) - 0.5) >= math.ceil(max(top, 0) - 0.5):
                    cols.append(c)
        bbox = info["target_bbox"]
        if cols:
            visible += 1
            assert (bbox[0], bbox[2]) == (min(cols), max(cols))
        else:
            assert bbox[0] == -1
    assert visible >= 10
