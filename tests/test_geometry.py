"""SE(2) algebra against plain trigonometry and matrices; the grid kernels against breadth-first references."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from hybridnav import geometry as G


def _matrix(p: np.ndarray) -> np.ndarray:
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([[c, -s, p[0]], [s, c, p[1]], [0.0, 0.0, 1.0]])


def _pose(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 2], m[1, 2], math.atan2(m[1, 0], m[0, 0])])


def _same_pose(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(a[:2], b[:2], atol=1e-12)
    assert abs(G.wrap_angle(a[2] - b[2])) < 1e-12


def test_compose_between_and_inverse_are_the_homogeneous_matrices() -> None:
    rng = np.random.default_rng(0)
    for _ in range(100):
        a, b = rng.uniform([-5, -5, -7], [5, 5, 7], (2, 3))
        _same_pose(G.compose(a, b), _pose(_matrix(a) @ _matrix(b)))
        _same_pose(G.between(a, b), _pose(np.linalg.inv(_matrix(a)) @ _matrix(b)))
        _same_pose(G.inverse(a), _pose(np.linalg.inv(_matrix(a))))
        _same_pose(G.compose(a, G.between(a, b)), b)
        for f in (G.compose, G.between):
            assert -math.pi <= f(a, b)[2] < math.pi


def test_the_array_forms_agree_with_the_single_pose_forms() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform([-5, -5, -4], [5, 5, 4])
    poses = rng.uniform([-5, -5, -4], [5, 5, 4], (20, 3))
    many = G.compose_all(a, poses)
    before = np.repeat(a[None], 20, axis=0)
    motion = G.between_all(before, poses)
    for k in range(20):
        _same_pose(many[k], G.compose(a, poses[k]))
        _same_pose(motion[k], G.between(a, poses[k]))
    pts = poses[:, :2]
    np.testing.assert_allclose(G.to_frame(G.transform(pts, a), a), pts, atol=1e-12)
    np.testing.assert_allclose(G.transform(pts, a), G.compose_all(a, poses)[:, :2], atol=1e-12)
    np.testing.assert_allclose(G.rotate(pts, 0.3), G.transform(pts, np.array([0.0, 0.0, 0.3])), atol=1e-12)


def test_the_yaw_quaternion_is_a_unit_rotation_about_z() -> None:
    for yaw in (-3.0, -0.5, 0.0, 1.2, 3.1):
        x, y, z, w = G.quaternion_from_yaw(yaw)
        assert (x, y) == (0.0, 0.0) and z * z + w * w == pytest.approx(1.0)
        assert math.atan2(2 * w * z, 1 - 2 * z * z) == pytest.approx(yaw)


def _bfs(mask: np.ndarray, seeds: list[tuple[int, int]], corners: bool) -> np.ndarray:
    """8-connected components by breadth-first search from each seed in turn, numbered in seed order."""
    labels = np.zeros(mask.shape, np.int32)
    n = 0
    for j0, i0 in seeds:
        if labels[j0, i0]:
            continue
        n += 1
        labels[j0, i0] = n
        todo = deque([(j0, i0)])
        while todo:
            j, i = todo.popleft()
            for dj in (-1, 0, 1):
                for di in (-1, 0, 1):
                    a, b = j + dj, i + di
                    if not (0 <= a < mask.shape[0] and 0 <= b < mask.shape[1]) or not mask[a, b] or labels[a, b]:
                        continue
                    if corners and dj and di and not (mask[j, b] and mask[a, i]):
                        continue
                    labels[a, b] = n
                    todo.append((a, b))
    return labels


def test_label8_matches_a_breadth_first_reference() -> None:
    rng = np.random.default_rng(3)
    for p in (0.2, 0.45, 0.6):
        mask = rng.random((37, 29)) < p
        labels, n = G.label8(mask)
        ref = _bfs(mask, list(zip(*np.nonzero(mask), strict=True)), corners=False)
        np.testing.assert_array_equal(labels, ref)
        assert n == ref.max()
        sizes = np.bincount(ref.ravel())[1:]
        np.testing.assert_array_equal(G.largest_component(mask), ref == 1 + int(np.argmax(sizes)))
    assert G.label8(np.zeros((3, 4), bool))[1] == 0
    assert not G.largest_component(np.zeros((3, 4), bool)).any()


def test_flood8_with_and_without_corner_cutting() -> None:
    rng = np.random.default_rng(4)
    for p in (0.45, 0.55, 0.7):
        mask = rng.random((31, 23)) < p
        for corners in (False, True):
            j, i = map(int, np.argwhere(mask)[0])
            np.testing.assert_array_equal(G.flood8(mask, j, i, corners), _bfs(mask, [(j, i)], corners) == 1)
    # two cells that touch only at a corner: joined by plain 8-connectivity, not by a search's moves
    diag = np.array([[True, False], [False, True]])
    assert G.flood8(diag, 0, 0).sum() == 2 and G.flood8(diag, 0, 0, corners=True).sum() == 1
    # a seed outside the mask still spreads into it
    assert G.flood8(np.array([[False, True, True]]), 0, 0).sum() == 3


def test_dilate8_grows_by_one_cell_without_wrapping() -> None:
    g = np.zeros((5, 6), bool)
    g[0, 0] = True
    d = G.dilate8(g)
    assert d.sum() == 4 and d[1, 1] and not d[4, 5]
