"""The exact squared Euclidean distance transform of a grid (Felzenszwalb and Huttenlocher's lower envelope of
parabolas, one dimension after the other)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _edt_1d(f: np.ndarray, n: int, d: np.ndarray, v: np.ndarray, z: np.ndarray) -> None:
    """Felzenszwalb-Huttenlocher 1-D squared distance transform of f[:n] into d[:n]."""
    k = 0
    v[0] = 0
    z[0] = -1e20
    z[1] = 1e20
    for q in range(1, n):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = 1e20
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        d[q] = (q - v[k]) * (q - v[k]) + f[v[k]]


@njit(cache=True)
def squared_edt(mask: np.ndarray) -> np.ndarray:
    """Exact squared Euclidean distance (cells) from each cell to the nearest True cell of ``mask``."""
    h, w = mask.shape
    big = 1e20
    out = np.empty((h, w))
    n = max(h, w)
    f = np.empty(n)
    d = np.empty(n)
    v = np.empty(n, dtype=np.int64)
    z = np.empty(n + 1)
    for i in range(w):
        for j in range(h):
            f[j] = 0.0 if mask[j, i] else big
        _edt_1d(f, h, d, v, z)
        for j in range(h):
            out[j, i] = d[j]
    for j in range(h):
        for i in range(w):
            f[i] = out[j, i]
        _edt_1d(f, w, d, v, z)
        for i in range(w):
            out[j, i] = d[i]
    return out
