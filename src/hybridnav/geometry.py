"""Planar geometry and grid labelling: the one home of SE(2) algebra, angle wrapping, frame changes, quaternions
about +z, 8-connected flood fill, component labelling and dilation.

Poses are ``(x, y, theta)`` arrays (m, m, rad, theta counter-clockwise from +x). ``compose(a, b)`` is ``a * b``: the
pose ``b``, given in the frame at ``a``, expressed in ``a``'s parent frame; ``between(a, b)`` is ``inv(a) * b``.
The single-pose functions use :mod:`math` (bit-for-bit what the planners and the SLAM front end always computed);
the ``*_all`` forms take ``(n, 3)`` arrays.

Grids are boolean ``(rows, cols)`` arrays indexed ``[j, i]`` (row = y, column = x). Their kernels compile with numba
on first use, so importing this module stays light (the command line and the ROS node load it).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])


def wrap_angle(a: float) -> float:
    """The angle ``a`` (rad) wrapped to [-pi, pi). The one wrap of the package: the numba kernels compile this very
    function (:data:`hybridnav.sim.kernels.wrap_angle`), :func:`wrap_angles` is its array form."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angles(a: np.ndarray) -> np.ndarray:
    """:func:`wrap_angle` of each element of ``a`` (rad)."""
    out: np.ndarray = (np.asarray(a, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi
    return out


# ---------------------------------------------------------------------------------------------- SE(2)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``b`` given in frame ``a``, expressed in ``a``'s parent frame: ``a * b`` (theta wrapped)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])])


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``b`` in frame ``a``: ``inv(a) * b`` (theta wrapped)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])


def inverse(a: np.ndarray) -> np.ndarray:
    """The inverse of the rigid transform ``a``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2])])


def compose_all(a: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Each of ``poses`` (n, 3), given in frame ``a`` (one pose), expressed in ``a``'s parent frame."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    c, s = math.cos(a[2]), math.sin(a[2])
    out = np.empty_like(p)
    out[:, 0] = a[0] + c * p[:, 0] - s * p[:, 1]
    out[:, 1] = a[1] + s * p[:, 0] + c * p[:, 1]
    out[:, 2] = wrap_angles(p[:, 2] + a[2])
    return out


def between_all(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Row by row, ``after`` (n, 3) in the frame of ``before`` (n, 3): the motion (dx, dy, dtheta) in the robot frame
    at ``before`` (dtheta wrapped)."""
    b = np.asarray(before, dtype=np.float64).reshape(-1, 3)
    a = np.asarray(after, dtype=np.float64).reshape(-1, 3)
    c, s = np.cos(b[:, 2]), np.sin(b[:, 2])
    dx, dy = a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angles(a[:, 2] - b[:, 2])], axis=1)


def transform(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``points`` (n, 2) from the frame at ``pose`` to its parent frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        (pose[0] + c * points[:, 0] - s * points[:, 1], pose[1] + s * points[:, 0] + c * points[:, 1])
    )


def to_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``points`` (n, 2) from the parent frame into the frame at ``pose`` (the inverse of :func:`transform`)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = points[:, 0] - pose[0], points[:, 1] - pose[1]
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy))


def rotate(vectors: np.ndarray, yaw: float) -> np.ndarray:
    """``vectors`` (n, 2) rotated by ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack((c * vectors[:, 0] - s * vectors[:, 1], s * vectors[:, 0] + c * vectors[:, 1]))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` rad about +z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


# ---------------------------------------------------------------------------------------------- grids


def _lazy_kernel(fn: F) -> F:
    """``fn`` compiled by numba (cached, without the GIL) on its first call; ``fn.py_func`` is the plain Python."""
    compiled: list[Any] = []

    @functools.wraps(fn)
    def call(*args: Any) -> Any:
        if not compiled:
            from numba import njit

            compiled.append(njit(cache=True, nogil=True)(fn))
        return compiled[0](*args)

    call.py_func = fn  # type: ignore[attr-defined]
    return call  # type: ignore[return-value]


@_lazy_kernel
def _label(mask: np.ndarray, labels: np.ndarray, sizes: np.ndarray, seed: int, corners: bool) -> int:
    """Number the 8-connected components of ``mask`` 1.. into ``labels`` (zeros in) in row-major order of their
    first cell, their sizes into ``sizes[1..]``; with ``seed`` >= 0 (the flat index j * cols + i) only the seed's
    component (the seed itself counts whether in ``mask`` or not). ``corners``: a diagonal step needs both cells
    beside it in ``mask`` (no corner cutting). Returns the number of components."""
    h, w = mask.shape
    stack = np.empty(h * w, np.int64)
    n = 0
    for c0 in range(h * w) if seed < 0 else range(seed, seed + 1):
        j0 = c0 // w
        i0 = c0 - j0 * w
        if seed < 0 and (not mask[j0, i0] or labels[j0, i0] != 0):
            continue
        n += 1
        labels[j0, i0] = n
        stack[0] = c0
        top = 1
        size = 0
        while top > 0:
            top -= 1
            c = stack[top]
            j = c // w
            i = c - j * w
            size += 1
            for dj in range(-1, 2):
                jj = j + dj
                if jj < 0 or jj >= h:
                    continue
                for di in range(-1, 2):
                    ii = i + di
                    if ii < 0 or ii >= w or not mask[jj, ii] or labels[jj, ii] != 0:
                        continue
                    if corners and dj != 0 and di != 0 and (not mask[j, ii] or not mask[jj, i]):
                        continue
                    labels[jj, ii] = n
                    stack[top] = jj * w + ii
                    top += 1
        sizes[n] = size
    return n


def _components(mask: np.ndarray, seed: int = -1, corners: bool = False) -> tuple[np.ndarray, np.ndarray, int]:
    m = np.ascontiguousarray(mask, dtype=np.bool_)
    labels = np.zeros(m.shape, np.int32)
    sizes = np.zeros(m.size + 1 if seed < 0 else 2, np.int64)
    n = _label(m, labels, sizes, seed, corners)
    return labels, sizes, int(n)


def label8(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The 8-connected components of a boolean grid: labels (int32, 0 outside ``mask``, 1..n inside, numbered in
    row-major order of each component's first cell) and n."""
    labels, _, n = _components(mask)
    return labels, n


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of ``mask`` (the first in row-major order among equals); all False when
    ``mask`` is."""
    labels, sizes, n = _components(mask)
    if n == 0:
        return np.zeros(labels.shape, np.bool_)
    keep: np.ndarray = labels == 1 + int(np.argmax(sizes[1 : n + 1]))
    return keep


def flood8(mask: np.ndarray, j: int, i: int, corners: bool = False) -> np.ndarray:
    """The cells of ``mask`` reachable from cell (j, i) by 8-connected steps (with ``corners``, a diagonal step needs
    both cells beside it: a grid search's moves without corner cutting). The seed counts as reachable."""
    labels, _, _ = _components(mask, int(j) * mask.shape[1] + int(i), bool(corners))
    seen: np.ndarray = labels == 1
    return seen


def dilate8(grid: np.ndarray) -> np.ndarray:
    """``grid`` (bool) grown by one cell in its 8-neighbourhood."""
    pad = np.pad(grid, 1)
    out = np.zeros_like(grid)
    h, w = grid.shape
    for dj in range(3):
        for di in range(3):
            out |= pad[dj : dj + h, di : di + w]
    return out
