"""The costmap's inflation layer: each cell's cost from its distance to the nearest lethal cell, ROS's formula
(:mod:`hybridnav.planning.costmap` states it), recomputed inside a window of the grid.

Only distances within the inflation radius change a cost, so the distance transform is bounded: the distance of
each cell to the nearest lethal cell in its column (two sweeps, capped a cell beyond the padding), then per row the
least ``di^2 + column_distance^2`` over the offsets ``|di| <= pad``. Within ``pad`` cells that is the exact squared
distance (the separable form of the Euclidean transform); beyond it every value is larger than ``pad^2`` and costs
nothing either way. Costs come from a table indexed by the squared distance in cells, built once per costmap with
the formula's own floats, so the layer is the same, cell for cell, as the formula evaluated at each cell
(``tests/planning/test_costmap.py`` holds it to a brute-force reference).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.planning.edt import _edt_1d

FREE = 0
INSCRIBED = 253
LETHAL = 254
NO_INFORMATION = 255


@njit(cache=True)
def cost_table(pad: int, res: float, inscribed: float, inflation: float, csf: float) -> np.ndarray:
    """The cost (uint8) of a free cell whose nearest lethal cell is ``k`` cells squared away, for ``k`` in
    ``[0, 2 (pad + 1)^2]`` (the last entry stands for every farther one)."""
    n = 2 * (pad + 1) * (pad + 1) + 1
    out = np.zeros(n, dtype=np.uint8)
    for k in range(n):
        d = math.sqrt(float(k)) * res
        if d <= inscribed:
            out[k] = INSCRIBED
        elif d <= inflation:
            out[k] = int(math.floor(252.0 * math.exp(-csf * (d - inscribed))))
    out[n - 1] = FREE
    return out


@njit(cache=True)
def inflate_window(
    lethal: np.ndarray,
    unknown: np.ndarray,
    cost: np.ndarray,
    j0: int,
    j1: int,
    i0: int,
    i1: int,
    pad: int,
    table: np.ndarray,
) -> None:
    """Recompute ``cost[j0:j1, i0:i1]`` from the lethal cells within ``pad`` cells of that window (``table`` from
    :func:`cost_table` with the same ``pad``; ``pad`` cells must reach beyond the inflation radius)."""
    h, w = lethal.shape
    if j1 <= j0 or i1 <= i0:
        return
    pj0, pj1 = max(0, j0 - pad), min(h, j1 + pad)
    pi0, pi1 = max(0, i0 - pad), min(w, i1 + pad)
    ph, pw = pj1 - pj0, pi1 - pi0
    cap = pad + 1
    far = table.shape[0] - 1
    # the distance (cells, capped at pad + 1) to the nearest lethal cell in the same column, squared
    col = np.empty((ph, pw))
    run = np.empty(pw)
    for i in range(pw):
        run[i] = 0.0 if lethal[pj0, pi0 + i] else cap
        col[0, i] = run[i]
    for jj in range(1, ph):
        for i in range(pw):
            run[i] = 0.0 if lethal[pj0 + jj, pi0 + i] else min(run[i] + 1.0, cap)
            col[jj, i] = run[i]
    for jj in range(ph - 2, -1, -1):
        for i in range(pw):
            run[i] = min(col[jj, i], run[i] + 1.0)
            col[jj, i] = run[i] * run[i]
    for i in range(pw):
        col[ph - 1, i] *= col[ph - 1, i]
    # per row, the lower envelope of the parabolas di^2 + col^2 (Felzenszwalb and Huttenlocher)
    d = np.empty(pw)
    v = np.empty(pw, dtype=np.int64)
    z = np.empty(pw + 1)
    for j in range(j0, j1):
        _edt_1d(col[j - pj0], pw, d, v, z)
        for i in range(i0, i1):
            if lethal[j, i]:
                cost[j, i] = LETHAL
                continue
            c = table[min(int(d[i - pi0]), far)]
            if unknown[j, i] and c == FREE:
                c = NO_INFORMATION
            cost[j, i] = c
