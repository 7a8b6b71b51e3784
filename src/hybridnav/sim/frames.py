"""The camera frames of N envs at once (numba, parallel over envs): the rendered frames, and the paper's sim detector
on them (the target's columns)."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from hybridnav.sim import camera
from hybridnav.sim.arrays import StaticScene, TargetShape
from hybridnav.sim.batch import P_CAM_F, P_CAM_H, P_CAM_X, P_WALL_H, sensor_pose


@njit(cache=True, parallel=True)
def _render_parallel(
    idx: np.ndarray,
    params: np.ndarray,
    poses: np.ndarray,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    tgt: np.ndarray,
    static: StaticScene,
    target: TargetShape,
    palette: np.ndarray,
    frames: np.ndarray,
) -> None:
    for q in prange(idx.shape[0]):
        i = idx[q]
        camera.render_frame(
            sensor_pose(poses[i], params[P_CAM_X], 0.0),
            params[P_CAM_F],
            params[P_CAM_H],
            params[P_WALL_H],
            static,
            dboxes[i],
            dcircles[i],
            tgt[i],
            target,
            palette,
            frames[i],
        )


@njit(cache=True)
def render_batch(
    idx: np.ndarray,
    params: np.ndarray,
    poses: np.ndarray,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    tgt: np.ndarray,
    s: tuple,
    t: tuple,
    palette: np.ndarray,
    frames: np.ndarray,
) -> None:
    """Render the camera frames of envs ``idx`` into ``frames`` (N, H, W, 3); the static scene and the target's
    shape as plain tuples."""
    _render_parallel(idx, params, poses, dboxes, dcircles, tgt, StaticScene(*s), TargetShape(*t), palette, frames)


@njit(cache=True, parallel=True)
def binarize_columns(frames: np.ndarray, idx: np.ndarray, r_min: float, ratio: float, out: np.ndarray) -> None:
    """The paper's sim detector on frames ``idx``: a pixel is target when R >= r_min and R >= ratio * G and
    R >= ratio * B; ``out[q] = (leftmost, rightmost)`` target column, (-1, -1) when none."""
    h = frames.shape[1]
    w = frames.shape[2]
    for q in prange(idx.shape[0]):
        i = idx[q]
        hit = np.zeros(w, dtype=np.bool_)
        for r in range(h):
            for c in range(w):
                red = float(frames[i, r, c, 0])
                if red >= r_min and red >= ratio * frames[i, r, c, 1] and red >= ratio * frames[i, r, c, 2]:
                    hit[c] = True
        left = -1
        right = -1
        for c in range(w):
            if hit[c]:
                if left < 0:
                    left = c
                right = c
        out[q, 0] = left
        out[q, 1] = right
