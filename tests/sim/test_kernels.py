"""Fast kernels against slow exact references (shapely, pure Python) on random scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, box
from shapely.geometry import Polygon as SPolygon

from hybridnav.sim import clearance, motion, noise, rays
from hybridnav.sim import kernels as K
from hybridnav.sim.arrays import StaticScene, TargetShape

MASK64 = (1 << 64) - 1


def splitmix_ref(key: int, counter: int) -> int:
    z = (key ^ (counter * 0x9E3779B97F4A7C15)) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def test_mix64_matches_reference() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        key = int(rng.integers(0, 2**63))
        ctr = int(rng.integers(0, 2**40))
        assert int(noise.mix64(np.uint64(key), np.uint64(ctr))) == splitmix_ref(key, ctr)


def test_normal_stream_statistics() -> None:
    z = np.array([noise.normal01(np.uint64(12345), np.uint64(c)) for c in range(20000)])
    assert abs(z.mean()) < 0.03
    assert abs(z.std() - 1.0) < 0.03
    u = np.array([noise.uniform01(np.uint64(7), np.uint64(c)) for c in range(20000)])
    assert u.min() > 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01


def rotated_box(cx: float, cy: float, yaw: float, hl: float, hw: float) -> SPolygon:
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(cx + c * lx - s * ly, cy + s * lx + c * ly) for lx, ly in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
    return SPolygon(pts)


def ref_ray_circle(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, r: float) -> float:
    """Closest-approach form: independent of the kernel's quadratic."""
    if math.hypot(ox - cx, oy - cy) <= r:
        return 0.0
    s = (cx - ox) * dx + (cy - oy) * dy  # projection of the centre on the ray
    px, py = ox + s * dx, oy + s * dy
    h = math.hypot(cx - px, cy - py)
    if s < 0 or h > r:
        return math.inf
    return s - math.sqrt(r * r - h * h)


def ref_ray_shapely(ox: float, oy: float, dx: float, dy: float, geom: object, far: float = 100.0) -> float:
    ray = LineString([(ox, oy), (ox + far * dx, oy + far * dy)])
    parts = getattr(geom, "geoms", [geom])
    best = math.inf
    for g in parts:
        inter = ray.intersection(g)
        if not inter.is_empty:
            best = min(best, float(shapely.distance(Point(ox, oy), inter)))
    return best


def random_scene(rng: np.random.Generator) -> tuple[dict[str, np.ndarray], list[SPolygon], list[tuple[float, ...]]]:
    boxes, polys_s, circles = [], [], []
    for _ in range(int(rng.integers(1, 5))):
        cx, cy = rng.uniform(-4, 4, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        hl, hw = rng.uniform(0.05, 1.0, 2)
        boxes.append([cx, cy, math.cos(yaw), math.sin(yaw), hl, hw, 0.0])
        polys_s.append(rotated_box(cx, cy, yaw, hl, hw))
    segs: list[list[float]] = []
    prange: list[list[int]] = []
    for _ in range(int(rng.integers(0, 3))):
        c = rng.uniform(-4, 4, 2)
        n = int(rng.integers(3, 7))
        ang = np.sort(rng.uniform(0, 2 * math.pi, n))
        rad = rng.uniform(0.2, 0.9, n)
        pts = [(c[0] + r * math.cos(a), c[1] + r * math.sin(a)) for a, r in zip(ang, rad, strict=True)]
        start = len(segs)
        for i in range(n):
            a, b = pts[i], pts[(i + 1) % n]
            segs.append([a[0], a[1], b[0], b[1], 1.0])
        prange.append([start, len(segs)])
        polys_s.append(SPolygon(pts))
    for _ in range(int(rng.integers(0, 4))):
        cx, cy = rng.uniform(-4, 4, 2)
        circles.append((cx, cy, rng.uniform(0.05, 0.8)))
    scene = {
        "boxes": np.array(boxes).reshape(-1, 7),
        "circles": np.array([[*c, 1.0] for c in circles]).reshape(-1, 4),
        "segs": np.array(segs).reshape(-1, 5),
        "polys": np.array(prange, dtype=np.int64).reshape(-1, 2),
        "grid": np.zeros((0, 0), dtype=np.uint8),
        "gmeta": np.array([0.0, 0.0, 1.0, 0.0, 1.0, 3.0]),
    }
    return scene, polys_s, circles


def as_S(sc: dict[str, np.ndarray]) -> StaticScene:
    return StaticScene(**{k: sc[k] for k in StaticScene._fields})


NO_DYN = (np.zeros((0, 7)), np.zeros((0, 4)))
NO_TARGET = TargetShape(np.zeros((1, 5)), -1, 4)
TG = np.array([0.0, 0.0, 1.0, 0.0])


@pytest.mark.parametrize("seed", range(6))
def test_ray_casting_matches_shapely_on_random_scenes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    scene, solids, circles = random_scene(rng)
    S = as_S(scene)
    union = shapely.GeometryCollection([shapely.make_valid(g) for g in solids])
    worst = 0.0
    n_hits = 0
    for _ in range(60):
        ox, oy = rng.uniform(-5, 5, 2)
        if any(g.covers(Point(ox, oy)) for g in solids) or any(
            math.hypot(ox - c[0], oy - c[1]) <= c[2] for c in circles
        ):
            continue
        angles = rng.uniform(-math.pi, math.pi, 16)
        dxs, dys = np.cos(angles), np.sin(angles)
        dist = np.empty(16)
        mat = np.empty(16, dtype=np.int64)
        rays.cast_fan(ox, oy, dxs, dys, math.inf, S, *NO_DYN, TG, NO_TARGET, dist, mat)
        for j in range(16):
            ref = ref_ray_shapely(ox, oy, dxs[j], dys[j], union)
            for c in circles:
                ref = min(ref, ref_ray_circle(ox, oy, dxs[j], dys[j], *c))
            single, _ = rays.cast_ray(ox, oy, dxs[j], dys[j], math.inf, S, *NO_DYN, TG, NO_TARGET)
            if math.isinf(ref):
                assert math.isinf(dist[j]) and math.isinf(single)
                continue
            n_hits += 1
            worst = max(worst, abs(dist[j] - ref), abs(single - ref))
    assert n_hits > 100
    assert worst < 1e-6, worst


def random_grid(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, object]:
    h, w = int(rng.integers(8, 25)), int(rng.integers(8, 25))
    occ = (rng.random((h, w)) < 0.15).astype(np.uint8)
    res = float(rng.uniform(0.05, 0.5))
    ox, oy = rng.uniform(-3, 3, 2)
    yaw = float(rng.uniform(-math.pi, math.pi)) if rng.random() < 0.5 else 0.0
    gmeta = np.array([ox, oy, math.cos(yaw), math.sin(yaw), res, 3.0])
    c, s = math.cos(yaw), math.sin(yaw)
    cells = []
    for j, i in zip(*np.nonzero(occ), strict=True):
        pts = []
        for gx, gy in ((i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)):
            pts.append((ox + c * gx * res - s * gy * res, oy + s * gx * res + c * gy * res))
        cells.append(SPolygon(pts))
    return occ, gmeta, shapely.unary_union(cells)


@pytest.mark.parametrize("seed", range(6))
def test_grid_dda_matches_shapely(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    occ, gmeta, union = random_grid(rng)
    h, w = occ.shape
    res = gmeta[4]
    worst = 0.0
    hits = 0
    for _ in range(300):
        # origins anywhere around the grid, inside free cells or outside it
        gx, gy = rng.uniform(-2, w + 2), rng.uniform(-2, h + 2)
        ox = gmeta[0] + gmeta[2] * gx * res - gmeta[3] * gy * res
        oy = gmeta[1] + gmeta[3] * gx * res + gmeta[2] * gy * res
        if union.intersects(Point(ox, oy)):
            continue
        a = rng.uniform(-math.pi, math.pi)
        dx, dy = math.cos(a), math.sin(a)
        t = K.ray_grid(ox, oy, dx, dy, math.inf, occ, gmeta)
        ref = ref_ray_shapely(ox, oy, dx, dy, union, far=(w + h + 10) * res)
        if math.isinf(ref):
            assert math.isinf(t)
        else:
            hits += 1
            worst = max(worst, abs(t - ref))
    assert hits > 50
    assert worst < 1e-6, worst


@pytest.mark.parametrize("seed", range(4))
def test_clearance_matches_shapely(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    scene, solids, circles = random_scene(rng)
    S = as_S(scene)
    union = shapely.GeometryCollection([shapely.make_valid(g) for g in solids])
    for _ in range(200):
        px, py = rng.uniform(-5, 5, 2)
        ref = 0.0 if any(g.covers(Point(px, py)) for g in solids) else float(union.distance(Point(px, py)))
        for c in circles:
            ref = min(ref, max(0.0, math.hypot(px - c[0], py - c[1]) - c[2]))
        got = clearance.clearance(px, py, 10.0, S, *NO_DYN)
        assert abs(got - ref) < 1e-9, (px, py, got, ref)


def test_grid_clearance_matches_shapely() -> None:
    rng = np.random.default_rng(7)
    occ, gmeta, union = random_grid(rng)
    for _ in range(200):
        px, py = rng.uniform(-4, 4, 2)
        horizon = 0.6
        got = K.grid_clearance(px, py, horizon, occ, gmeta)
        ref = min(float(union.distance(Point(px, py))), horizon)
        assert abs(got - ref) < 1e-9


def test_unicycle_integration_is_exact_arc() -> None:
    # constant (v, w) traces a circle of radius v / w: the endpoint is on it and the heading is theta0 + w dt
    x, y, th = motion.integrate_unicycle(0.0, 0.0, 0.0, 0.2, 1.0, math.pi)
    assert abs(x) < 1e-12 and abs(y - 0.4) < 1e-12 and abs(abs(th) - math.pi) < 1e-12
    x, y, th = motion.integrate_unicycle(1.0, 2.0, math.pi / 2, 0.22, 0.0, 0.5)
    assert abs(x - 1.0) < 1e-12 and abs(y - 2.11) < 1e-12


def test_box_and_circle_kernels_against_shapely_box() -> None:
    b = box(-0.5, -0.25, 0.5, 0.25)
    for a in np.linspace(-math.pi, math.pi, 37):
        dx, dy = math.cos(a), math.sin(a)
        t = K.ray_box(-2.0, 0.1, dx, dy, 0.0, 0.0, 1.0, 0.0, 0.5, 0.25)
        ref = ref_ray_shapely(-2.0, 0.1, dx, dy, b)
        assert (math.isinf(t) and math.isinf(ref)) or abs(t - ref) < 1e-9
    assert K.ray_box(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.5, 0.25) == 0.0  # origin inside
    assert K.ray_circle(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) == 0.0
