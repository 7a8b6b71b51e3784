"""The scan matcher's compiled kernels against their plain-Python references, and the refinements against known
poses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav.geometry import transform
from hybridnav.slam import bnb
from hybridnav.slam import kernels as K
from hybridnav.slam import reference as R
from hybridnav.slam.scan import Field, scan_normals


def test_distance_field_equals_its_reference() -> None:
    rng = np.random.default_rng(0)
    for sigma in (0.02, 0.05, 0.12):
        pts = rng.uniform(-0.3, 0.6, (7, 2))
        got, nearest = K.distance_field(pts, -0.5, -0.4, 0.05, 18, 22, sigma)
        want = R.splat_field_reference(pts, -0.5, -0.4, 0.05, 18, 22, sigma)
        np.testing.assert_allclose(got, want, atol=1e-6)
        assert got.max() > 0.5
        # each cell's nearest point, by brute force (within 3 sigma; -1 beyond)
        for i in range(18):
            for j in range(22):
                c = np.array([-0.5 + (j + 0.5) * 0.05, -0.4 + (i + 0.5) * 0.05])
                d = np.hypot(*(pts - c).T)
                if d.min() > 3 * sigma + 1e-6:
                    assert nearest[i, j] == -1
                elif d.min() < 3 * sigma - 1e-6:
                    assert d[nearest[i, j]] == pytest.approx(d.min(), abs=1e-6)


def test_correlative_search_equals_its_reference() -> None:
    rng = np.random.default_rng(1)
    field = rng.random((30, 30)).astype(np.float32)
    pts = rng.uniform(-0.4, 0.4, (12, 2))
    for pen in ((0.0, 0.0, 0.0, 0.0), (0.5, 1.0, 0.5, 0.9)):
        got = K.correlative_search(pts, field, 0.0, 0.0, 0.05, 0.75, 0.7, 0.1, 4, 2, 0.2, 0.05, np.array(pen))
        want = R.correlative_search_reference(pts, field, 0.0, 0.0, 0.05, (0.75, 0.7, 0.1), 4, 2, 0.2, 0.05, pen)
        np.testing.assert_allclose(got[:4], want, atol=1e-9)


def test_branch_and_bound_finds_the_exhaustive_optimum() -> None:
    rng = np.random.default_rng(2)
    for trial in range(6):
        field = (rng.random((40, 36)) ** 3).astype(np.float32)
        pts = rng.uniform(-0.5, 0.5, (15, 2))
        pool = bnb.max_pool_stack(field, 3)
        guess = (float(rng.uniform(0.5, 1.2)), float(rng.uniform(0.5, 1.2)), float(rng.uniform(-1, 1)))
        got = bnb.branch_and_bound(pts, pool, 0.0, 0.0, 0.05, *guess, 9, 0.3, 0.1, 0.0, np.zeros((0, 3)), 0.0, 0.0)
        want = R.exhaustive_search_reference(pts, field, 0.0, 0.0, 0.05, guess, 9, 0.3, 0.1)
        assert got[3] == pytest.approx(want, abs=1e-6), trial
        # the pose it returns scores what it says
        assert R.cell_score_reference(pts, field, 0.0, 0.0, 0.05, tuple(got[:3])) == pytest.approx(got[3], abs=1e-6)
        # with the optimum's neighbourhood left out: the best of the rest
        ex = got[None, :3].copy()
        got2 = bnb.branch_and_bound(pts, pool, 0.0, 0.0, 0.05, *guess, 9, 0.3, 0.1, 0.0, ex, 0.12, 0.15)
        want2 = R.exhaustive_search_reference(
            pts, field, 0.0, 0.0, 0.05, guess, 9, 0.3, 0.1, (tuple(ex[0]),), 0.12, 0.15
        )
        assert got2[3] == pytest.approx(want2, abs=1e-6) and got2[3] <= got[3]


def test_max_pool_bounds_every_block() -> None:
    rng = np.random.default_rng(3)
    field = rng.random((13, 11)).astype(np.float32)
    pool = bnb.max_pool_stack(field, 3)
    for lev in range(4):
        s = 1 << lev
        for i in range(13):
            for j in range(11):
                assert pool[lev, i, j] == field[i : i + s, j : j + s].max()


def test_bilinear_equals_its_reference() -> None:
    rng = np.random.default_rng(4)
    field = rng.random((9, 12)).astype(np.float32)
    for x, y in rng.uniform(-0.1, 0.7, (200, 2)):
        got = K.bilinear(field, 0.0, 0.0, 0.05, x, y)[0]
        assert got == pytest.approx(R.interpolate_reference(field, 0.0, 0.0, 0.05, x, y), abs=1e-6)


def test_bilinear_gradient_is_the_derivative() -> None:
    rng = np.random.default_rng(5)
    field = rng.random((9, 12)).astype(np.float32)
    h = 1e-6
    for x, y in rng.uniform(0.06, 0.5, (50, 2)):
        _, gx, gy = K.bilinear(field, 0.0, 0.0, 0.05, x, y)
        fx = (K.bilinear(field, 0.0, 0.0, 0.05, x + h, y)[0] - K.bilinear(field, 0.0, 0.0, 0.05, x - h, y)[0]) / 2 / h
        fy = (K.bilinear(field, 0.0, 0.0, 0.05, x, y + h)[0] - K.bilinear(field, 0.0, 0.0, 0.05, x, y - h)[0]) / 2 / h
        assert gx == pytest.approx(fx, abs=1e-3) and gy == pytest.approx(fy, abs=1e-3)


def test_ray_casting_walks_the_line_and_marks_the_end() -> None:
    """Bresenham's walk: one cell per step along the major axis, 8-connected from the start cell to the end cell,
    each cell within half a cell (along the minor axis) of the line between the two cells' centres; misses on the
    way, the hit (or a miss) at the end, as the dense reference line says."""
    rng = np.random.default_rng(6)
    for _ in range(300):
        o, e = rng.uniform(0.0, 1.0, 2), rng.uniform(0.0, 1.0, 2)
        hit = bool(rng.random() < 0.5)
        lo = np.zeros((20, 20))
        K.cast_log_odds(lo, 0.0, 0.0, 0.05, o[None], e[None], np.array([hit]), 1.0, -0.25, -10.0, 10.0)
        cells = {(int(i), int(j)) for i, j in zip(*np.nonzero(lo), strict=True)}
        (i0, j0), (i1, j1) = (int(o[1] // 0.05), int(o[0] // 0.05)), (int(e[1] // 0.05), int(e[0] // 0.05))
        assert (lo[i1, j1] > 0) == hit and (i0, j0) in cells
        assert len(cells) == max(abs(i1 - i0), abs(j1 - j0)) + 1
        for i, j in cells:  # on the line between the centres, to half a cell along the minor axis
            if abs(j1 - j0) >= abs(i1 - i0) and j1 != j0:
                assert abs(i - (i0 + (j - j0) * (i1 - i0) / (j1 - j0))) <= 0.5 + 1e-9
            elif i1 != i0:
                assert abs(j - (j0 + (i - i0) * (j1 - j0) / (i1 - i0))) <= 0.5 + 1e-9
        want = R.cast_log_odds_reference((20, 20), 0.0, 0.0, 0.05, (o[0], o[1]), (e[0], e[1]), hit)
        assert all(v == ("hit" if lo[c] > 0 else "miss") for c, v in want.items() if c in cells)


def _room() -> tuple[np.ndarray, np.ndarray]:
    """Points every 2 cm on the walls of a 4 x 3 m room with a 1 m box in it, in scan-like order per wall."""
    walls = [((-2, -1.5), (2, -1.5)), ((2, -1.5), (2, 1.5)), ((2, 1.5), (-2, 1.5)), ((-2, 1.5), (-2, -1.5)),
             ((0.3, 0.2), (1.3, 0.2)), ((1.3, 0.2), (1.3, 0.9))]  # fmt: skip
    segs = []
    for (ax, ay), (bx, by) in walls:
        n = int(math.hypot(bx - ax, by - ay) / 0.02)
        t = np.linspace(0, 1, n, endpoint=False)[:, None]
        segs.append(np.array([ax, ay]) + t * (np.array([bx, by]) - np.array([ax, ay])))
    pts = np.concatenate(segs)
    return pts, scan_normals(pts, 0.05)


@pytest.mark.parametrize("offset", [(0.03, -0.02, 0.015), (-0.04, 0.03, -0.02)])
def test_icp_and_field_refinement_recover_a_known_pose(offset: tuple[float, float, float]) -> None:
    ref, normals = _room()
    truth = np.array([0.2, -0.1, 0.3])
    # the sensor's view: the room's points seen from the true pose (every third, in the sensor frame)
    c, s = math.cos(truth[2]), math.sin(truth[2])
    d = ref[::3] - truth[:2]
    local = np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]))
    np.testing.assert_allclose(transform(local, truth), ref[::3], atol=1e-12)
    f = Field.of(ref, 0.025, 0.05, normals=normals)
    assert f.nearest is not None and f.ref is not None and f.normals is not None
    start = truth + np.asarray(offset)
    icp = K.icp_refine(local, f.ref, f.normals, f.nearest, f.ox, f.oy, f.res, start, 30, 0.15, 0.025)
    assert np.abs(icp[:3] - truth).max() < 1e-3 and icp[3] > 0.9 * len(local)
    gn = K.refine(local, f.values, f.ox, f.oy, f.res, start, 40)
    assert np.hypot(*(gn[:2] - truth[:2])) < 0.01 and abs(gn[2] - truth[2]) < 0.005
    assert gn[3] > 0.9
