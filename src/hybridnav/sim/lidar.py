"""The 2D LiDAR (numba): one env's scan from its mount, with range limits, noise and dropouts drawn from the env's
own random stream."""

from __future__ import annotations

import numpy as np
from numba import njit

from hybridnav.sim import noise
from hybridnav.sim.arrays import StaticScene, TargetShape
from hybridnav.sim.layout import (
    STREAM_DROPOUT,
    STREAM_LIDAR,
)
from hybridnav.sim.rays import cast_fan, fan_directions

INF = np.inf


@njit(cache=True)
def lidar_scan(
    pose: np.ndarray,
    ca: np.ndarray,
    sa: np.ndarray,
    min_r: float,
    max_r: float,
    noise_std: float,
    dropout: float,
    no_return: float,
    key: int,
    counter: int,
    S: StaticScene,
    dboxes: np.ndarray,
    dcircles: np.ndarray,
    tg: np.ndarray,
    T: TargetShape,
    out: np.ndarray,
) -> float:
    """Fill ``out`` (k,) with one scan (m) from ``pose``, beams at angles given by their cos ``ca`` and sin
    ``sa`` in the robot frame; return the smallest true range (m) for the reward and safety terms. Noise and
    dropouts come from the (key, counter) stream."""
    k = ca.shape[0]
    dxs = np.empty(k)
    dys = np.empty(k)
    mat = np.empty(k, dtype=np.int64)
    fan_directions(pose[2], ca, sa, dxs, dys)
    cast_fan(pose[0], pose[1], dxs, dys, max_r, S, dboxes, dcircles, tg, T, out, mat)
    kn = noise.stream_key(key, STREAM_LIDAR, counter)
    kd = noise.stream_key(key, STREAM_DROPOUT, counter)
    true_min = INF
    for j in range(k):
        d = out[j]
        true_min = min(true_min, d)
        if noise_std > 0.0 and d <= max_r:
            d = d + noise_std * noise.normal01(kn, j)
        if d < min_r or d > max_r or (dropout > 0.0 and noise.uniform01(kd, j) < dropout):
            d = no_return
        out[j] = d
    return true_min
