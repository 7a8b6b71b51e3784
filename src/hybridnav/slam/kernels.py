"""The scan matcher's compiled kernels: the smeared likelihood field of a set of points (with each cell's nearest
point), the correlative search over
(x, y, yaw) with slam_toolbox's penalty for straying from the guess, the Gauss-Newton refinement on the bilinearly
interpolated field, ICP, and log-odds ray casting of the map (branch and bound: :mod:`hybridnav.slam.bnb`).

Frames and units: points are (x, y) in metres; a pose is (x, y, yaw) in metres and radians; a field's cell (i, j)
(row i along +y, column j along +x) covers ``[ox + j*res, ox + (j+1)*res) x [oy + i*res, oy + (i+1)*res)`` and its
value (0..1) stands for the cell's centre. :mod:`hybridnav.slam.reference` holds the plain-Python versions the tests
hold these to."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def distance_field(
    points: np.ndarray, ox: float, oy: float, res: float, h: int, w: int, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """The likelihood field of ``points`` (N, 2) (map frame, m) and each cell's nearest point: a cell holds
    exp(-d^2 / (2 sigma^2)) for d the distance from its centre to the nearest point (the max of the points'
    Gaussians), cut to 0 beyond 3 sigma; and that point's index, -1 beyond 3 sigma (ties: the lower index)."""
    values = np.zeros((h, w), np.float32)
    nearest = np.full((h, w), -1, np.int32)
    best = np.full((h, w), np.inf, np.float32)
    rad = max(1, int(math.ceil(3.0 * sigma / res)))
    cut2 = 9.0 * sigma * sigma
    for k in range(points.shape[0]):
        px, py = points[k, 0], points[k, 1]
        cj = int(math.floor((px - ox) / res))
        ci = int(math.floor((py - oy) / res))
        for i in range(max(0, ci - rad), min(h, ci + rad + 1)):
            dy = oy + (i + 0.5) * res - py
            for j in range(max(0, cj - rad), min(w, cj + rad + 1)):
                dx = ox + (j + 0.5) * res - px
                d2 = dx * dx + dy * dy
                if d2 <= cut2 and d2 < best[i, j]:
                    best[i, j] = d2
                    nearest[i, j] = k
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    for i in range(h):
        for j in range(w):
            if nearest[i, j] >= 0:
                values[i, j] = math.exp(-best[i, j] * inv2s2)
    return values, nearest


@njit(cache=True, nogil=True)
def _penalty(d2: float, a: float, dist_var: float, ang_var: float, min_d: float, min_a: float) -> float:
    pd = max(min_d, 1.0 - 0.2 * d2 / dist_var)
    pa = max(min_a, 1.0 - 0.2 * a * a / ang_var)
    return pd * pa


@njit(cache=True, nogil=True)
def correlative_search(
    points: np.ndarray,
    field: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    x0: float,
    y0: float,
    th0: float,
    half_cells: int,
    step_cells: int,
    half_angle: float,
    angle_step: float,
    penalties: np.ndarray,
) -> np.ndarray:
    """The best pose of ``points`` (N, 2, sensor frame, m) on ``field`` among a grid around (x0, y0, th0): x and y
    by ``step_cells`` cells up to ``half_cells`` cells either way, yaw by ``angle_step`` up to ``half_angle`` (rad)
    either way. The response of a pose is the mean field value at the points' cells, times slam_toolbox's
    penalty for distance and angle from the guess (``penalties``: distance variance m^2, angle variance rad^2,
    minimum distance penalty, minimum angle penalty; a variance <= 0 turns the penalty off). Returns
    (x, y, yaw, penalized response, raw response)."""
    n = points.shape[0]
    h, w = field.shape
    best = np.array([x0, y0, th0, -1.0, 0.0])
    if n == 0:
        return best
    na = int(round(half_angle / angle_step)) if angle_step > 0 else 0
    ci = np.empty(n, np.int64)
    cj = np.empty(n, np.int64)
    flat_index = np.empty(n, np.int64)
    flat = field.ravel()
    nd = len(range(-half_cells, half_cells + 1, step_cells))
    sums = np.zeros((nd, nd))
    use_pen = penalties[0] > 0 and penalties[1] > 0
    for ia in range(-na, na + 1):
        da = ia * angle_step
        th = th0 + da
        c, s = math.cos(th), math.sin(th)
        lo_i, hi_i, lo_j, hi_j = h, -1, w, -1
        for k in range(n):
            px = x0 + c * points[k, 0] - s * points[k, 1]
            py = y0 + s * points[k, 0] + c * points[k, 1]
            cj[k] = int(math.floor((px - ox) / res))
            ci[k] = int(math.floor((py - oy) / res))
            flat_index[k] = ci[k] * w + cj[k]
            lo_i, hi_i = min(lo_i, ci[k]), max(hi_i, ci[k])
            lo_j, hi_j = min(lo_j, cj[k]), max(hi_j, cj[k])
        # every point stays on the field at every offset: no bounds to check, and each point adds its patch of
        # the field to every offset's sum at once (the same sums, in the same order; the patch's rows are local)
        inside = lo_i - half_cells >= 0 and hi_i + half_cells < h and lo_j - half_cells >= 0 and hi_j + half_cells < w
        if inside:
            sums[:] = 0.0
            for k in range(n):
                base = flat_index[k]
                for a in range(nd):
                    row = base + (a * step_cells - half_cells) * w - half_cells
                    for b in range(nd):
                        sums[a, b] += flat[row + b * step_cells]
        for a in range(nd):
            di = a * step_cells - half_cells
            for b in range(nd):
                dj = b * step_cells - half_cells
                if inside:
                    acc = sums[a, b]
                else:
                    acc = 0.0
                    for k in range(n):
                        i = ci[k] + di
                        j = cj[k] + dj
                        if 0 <= i < h and 0 <= j < w:
                            acc += field[i, j]
                raw = acc / n
                resp = raw
                if use_pen:
                    d2 = (di * res) ** 2 + (dj * res) ** 2
                    resp = raw * _penalty(d2, da, penalties[0], penalties[1], penalties[2], penalties[3])
                if resp > best[3]:
                    best[0] = x0 + dj * res
                    best[1] = y0 + di * res
                    best[2] = th
                    best[3] = resp
                    best[4] = raw
    return best


@njit(cache=True, nogil=True)
def bilinear(field: np.ndarray, ox: float, oy: float, res: float, x: float, y: float) -> tuple[float, float, float]:
    """The field's value at (x, y) (m) interpolated between cell centres, and its gradient (per m); 0 outside."""
    h, w = field.shape
    u = (x - ox) / res - 0.5
    v = (y - oy) / res - 0.5
    j0 = int(math.floor(u))
    i0 = int(math.floor(v))
    fu = u - j0
    fv = v - i0
    if i0 < 0 or j0 < 0 or i0 + 1 >= h or j0 + 1 >= w:
        return 0.0, 0.0, 0.0
    f00 = field[i0, j0]
    f01 = field[i0, j0 + 1]
    f10 = field[i0 + 1, j0]
    f11 = field[i0 + 1, j0 + 1]
    val = (1 - fv) * ((1 - fu) * f00 + fu * f01) + fv * ((1 - fu) * f10 + fu * f11)
    gu = (1 - fv) * (f01 - f00) + fv * (f11 - f10)
    gv = (1 - fu) * (f10 - f00) + fu * (f11 - f01)
    return val, gu / res, gv / res


@njit(cache=True, nogil=True)
def _field_cost(points: np.ndarray, field: np.ndarray, ox: float, oy: float, res: float, pose: np.ndarray) -> float:
    """sum (1 - field(T p))^2 over ``points`` (sensor frame) placed at ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    cost = 0.0
    for k in range(points.shape[0]):
        px = pose[0] + c * points[k, 0] - s * points[k, 1]
        py = pose[1] + s * points[k, 0] + c * points[k, 1]
        cost += (1.0 - bilinear(field, ox, oy, res, px, py)[0]) ** 2
    return cost


@njit(cache=True, nogil=True)
def mean_value(points: np.ndarray, field: np.ndarray, ox: float, oy: float, res: float, pose: np.ndarray) -> float:
    """The mean interpolated field value at ``points`` (sensor frame) placed at ``pose``."""
    n = points.shape[0]
    if n == 0:
        return 0.0
    c, s = math.cos(pose[2]), math.sin(pose[2])
    acc = 0.0
    for k in range(n):
        px = pose[0] + c * points[k, 0] - s * points[k, 1]
        py = pose[1] + s * points[k, 0] + c * points[k, 1]
        acc += bilinear(field, ox, oy, res, px, py)[0]
    return float(acc / n)


@njit(cache=True, nogil=True)
def _solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with a x = b for a 3x3 ``a`` by Cramer's rule (NaN when singular)."""
    det = (
        a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
        - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
        + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
    )
    out = np.full(3, np.nan)
    if abs(det) < 1e-300:
        return out
    for c in range(3):
        m = a.copy()
        for r in range(3):
            m[r, c] = b[r]
        out[c] = (
            m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
            - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0])
        ) / det
    return out


@njit(cache=True, nogil=True)
def refine(
    points: np.ndarray, field: np.ndarray, ox: float, oy: float, res: float, pose0: np.ndarray, iterations: int
) -> np.ndarray:
    """Gauss-Newton (with Levenberg-Marquardt damping) on sum (1 - field(T p))^2 over the points, from ``pose0``.
    Returns (x, y, yaw, mean interpolated field value)."""
    n = points.shape[0]
    pose = pose0.copy()
    cost = _field_cost(points, field, ox, oy, res, pose)
    lam = 1e-3
    hm = np.zeros((3, 3))
    g = np.zeros(3)
    for _ in range(iterations):
        hm[:] = 0.0
        g[:] = 0.0
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for k in range(n):
            lx, ly = points[k, 0], points[k, 1]
            px = pose[0] + c * lx - s * ly
            py = pose[1] + s * lx + c * ly
            v, gx, gy = bilinear(field, ox, oy, res, px, py)
            r = 1.0 - v
            # d r / d (x, y, yaw) = -grad . d p / d pose
            j0 = -gx
            j1 = -gy
            j2 = -(gx * (-s * lx - c * ly) + gy * (c * lx - s * ly))
            jj = (j0, j1, j2)
            for a in range(3):
                g[a] += jj[a] * r
                for b in range(3):
                    hm[a, b] += jj[a] * jj[b]
        improved = False
        for _try in range(6):
            a_m = hm.copy()
            for d in range(3):
                a_m[d, d] += lam * (hm[d, d] + 1e-9)
            step = _solve3(a_m, -g)
            if not np.isfinite(step).all():
                break
            cand = pose + step
            new_cost = _field_cost(points, field, ox, oy, res, cand)
            if new_cost < cost:
                pose = cand
                done = cost - new_cost < 1e-9 * max(cost, 1e-12)
                cost = new_cost
                lam = max(lam * 0.3, 1e-7)
                improved = True
                if done:
                    improved = False
                break
            lam *= 10.0
        if not improved:
            break
    out = np.empty(4)
    out[:3] = pose
    out[3] = mean_value(points, field, ox, oy, res, pose)
    return out


@njit(cache=True, nogil=True)
def cast_log_odds(
    log_odds: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    origins: np.ndarray,
    ends: np.ndarray,
    hits: np.ndarray,
    l_hit: float,
    l_miss: float,
    l_min: float,
    l_max: float,
) -> None:
    """Add each ray's evidence to ``log_odds`` (H, W) in place: ``l_miss`` on the cells the ray from ``origins[k]``
    to ``ends[k]`` (map frame, m) crosses, ``l_hit`` on its end cell when ``hits[k]`` (else the end cell is free
    too); clamped to [l_min, l_max]. Cells are walked with Bresenham's line."""
    h, w = log_odds.shape
    for k in range(origins.shape[0]):
        j0 = int(math.floor((origins[k, 0] - ox) / res))
        i0 = int(math.floor((origins[k, 1] - oy) / res))
        j1 = int(math.floor((ends[k, 0] - ox) / res))
        i1 = int(math.floor((ends[k, 1] - oy) / res))
        dj = abs(j1 - j0)
        di = -abs(i1 - i0)
        sj = 1 if j0 < j1 else -1
        si = 1 if i0 < i1 else -1
        err = dj + di
        i, j = i0, j0
        while not (i == i1 and j == j1):
            if 0 <= i < h and 0 <= j < w:
                log_odds[i, j] = max(l_min, log_odds[i, j] + l_miss)
            e2 = 2 * err
            if e2 >= di:
                err += di
                j += sj
            if e2 <= dj:
                err += dj
                i += si
        if 0 <= i1 < h and 0 <= j1 < w:
            if hits[k]:
                log_odds[i1, j1] = min(l_max, log_odds[i1, j1] + l_hit)
            else:
                log_odds[i1, j1] = max(l_min, log_odds[i1, j1] + l_miss)


@njit(cache=True, nogil=True)
def icp_refine(
    points: np.ndarray,
    ref: np.ndarray,
    normals: np.ndarray,
    nearest: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    pose0: np.ndarray,
    iterations: int,
    max_dist: float,
    huber: float,
) -> np.ndarray:
    """Point-to-line ICP of ``points`` (sensor frame) against ``ref`` (map frame) with unit ``normals`` (a zero
    normal: no line there), nearest neighbours looked up in ``nearest`` (:func:`distance_field`): Gauss-Newton on
    the Huber-weighted distances n . (T p - q) of the pairs closer than ``max_dist`` (m), from ``pose0``. Returns
    (x, y, yaw, pairs used, RMS distance of the pairs in m); the pose stays ``pose0`` without 3 pairs."""
    h, w = nearest.shape
    pose = pose0.copy()
    used = 0
    rms = 0.0
    hm = np.zeros((3, 3))
    g = np.zeros(3)
    for _ in range(iterations):
        hm[:] = 0.0
        g[:] = 0.0
        c, s = math.cos(pose[2]), math.sin(pose[2])
        used = 0
        ss = 0.0
        for k in range(points.shape[0]):
            lx, ly = points[k, 0], points[k, 1]
            px = pose[0] + c * lx - s * ly
            py = pose[1] + s * lx + c * ly
            j = int(math.floor((px - ox) / res))
            i = int(math.floor((py - oy) / res))
            if i < 0 or j < 0 or i >= h or j >= w:
                continue
            q = nearest[i, j]
            if q < 0:
                continue
            nx, ny = normals[q, 0], normals[q, 1]
            if nx == 0.0 and ny == 0.0:
                continue
            ex, ey = px - ref[q, 0], py - ref[q, 1]
            if ex * ex + ey * ey > max_dist * max_dist:
                continue
            r = nx * ex + ny * ey
            wgt = 1.0 if abs(r) <= huber else huber / abs(r)
            j0, j1 = nx, ny
            j2 = nx * (-s * lx - c * ly) + ny * (c * lx - s * ly)
            jj = (j0, j1, j2)
            for a in range(3):
                g[a] += wgt * jj[a] * r
                for b in range(3):
                    hm[a, b] += wgt * jj[a] * jj[b]
            used += 1
            ss += r * r
        if used < 3:
            break
        rms = math.sqrt(ss / used)
        for d in range(3):
            hm[d, d] += 1e-9 + 1e-6 * hm[d, d]
        step = _solve3(hm, -g)
        if not np.isfinite(step).all():
            break
        pose = pose + step
        if abs(step[0]) < 1e-5 and abs(step[1]) < 1e-5 and abs(step[2]) < 1e-6:
            break
    out = np.empty(5)
    out[:3] = pose
    out[3] = used
    out[4] = rms
    return out
