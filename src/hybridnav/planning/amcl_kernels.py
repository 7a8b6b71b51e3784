"""AMCL's compiled kernels (:mod:`hybridnav.planning.amcl` describes the model): the odometry motion update, the
likelihood-field weights, low-variance resampling, KLD sampling's bound and bin count, the heaviest cluster's mean.
The tests hold them equal to the plain-Python references in :mod:`hybridnav.planning.reference`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim.kernels import wrap_angle

TWO_PI = 2.0 * math.pi


_EMPTY = np.int64(-(2**62))


@njit(cache=True)
def motion_update(
    particles: np.ndarray,
    rot1: float,
    trans: float,
    rot2: float,
    noise: np.ndarray,
    a1: float,
    a2: float,
    a3: float,
    a4: float,
) -> None:
    """Move every particle (n, 3: x, y m; theta rad; map frame) by the odometry change (rot1, trans, rot2),
    perturbed with the standard normals ``noise`` (n, 3) scaled by the alpha-model's deviations. In place."""
    r1n = min(abs(wrap_angle(rot1)), abs(wrap_angle(rot1 - math.pi)))
    r2n = min(abs(wrap_angle(rot2)), abs(wrap_angle(rot2 - math.pi)))
    s_r1 = math.sqrt(a1 * r1n * r1n + a2 * trans * trans)
    s_t = math.sqrt(a3 * trans * trans + a4 * r1n * r1n + a4 * r2n * r2n)
    s_r2 = math.sqrt(a1 * r2n * r2n + a2 * trans * trans)
    for k in range(particles.shape[0]):
        r1h = rot1 - s_r1 * noise[k, 0]
        th = trans - s_t * noise[k, 1]
        r2h = rot2 - s_r2 * noise[k, 2]
        a = particles[k, 2] + r1h
        particles[k, 0] += th * math.cos(a)
        particles[k, 1] += th * math.sin(a)
        particles[k, 2] = wrap_angle(a + r2h)


@njit(cache=True)
def likelihood_field(
    particles: np.ndarray,
    weights: np.ndarray,
    ranges: np.ndarray,
    cos_a: np.ndarray,
    sin_a: np.ndarray,
    gauss: np.ndarray,
    outside: float,
    x0: float,
    y0: float,
    res: float,
    z_hit: float,
    z_rand_mult: float,
) -> float:
    """Multiply each particle's weight by AMCL's likelihood-field p = 1 + sum_beams pz^3 (see the module
    docstring), in place, and return the sum of the new weights.

    ``ranges`` (b,) are valid returns (m) at beam angles with cosines/sines ``cos_a``/``sin_a`` (robot frame);
    ``gauss`` (h, w) is exp(-d^2 / (2 sigma^2)) per map cell (row j = y), ``outside`` its value off the map."""
    h, w = gauss.shape
    inv = 1.0 / res
    total = 0.0
    for k in range(particles.shape[0]):
        x = particles[k, 0]
        y = particles[k, 1]
        c = math.cos(particles[k, 2])
        s = math.sin(particles[k, 2])
        p = 1.0
        for b in range(ranges.shape[0]):
            r = ranges[b]
            ex = x + r * (c * cos_a[b] - s * sin_a[b])
            ey = y + r * (s * cos_a[b] + c * sin_a[b])
            i = int(math.floor((ex - x0) * inv))
            j = int(math.floor((ey - y0) * inv))
            g = gauss[j, i] if (0 <= i < w and 0 <= j < h) else outside
            pz = z_hit * g + z_rand_mult
            p += pz * pz * pz
        weights[k] *= p
        total += weights[k]
    return total


@njit(cache=True)
def low_variance_resample(weights: np.ndarray, m: int, u0: float) -> np.ndarray:
    """Indices of ``m`` draws from the normalized ``weights`` by low-variance (systematic) sampling: pointers
    (u0 + k) / m for k < m, with u0 in [0, 1)."""
    n = weights.shape[0]
    out = np.empty(m, dtype=np.int64)
    c = weights[0]
    i = 0
    for k in range(m):
        u = (u0 + k) / m
        while u > c and i < n - 1:
            i += 1
            c += weights[i]
        out[k] = i
    return out


@njit(cache=True, inline="always")
def _bin_key(x: float, y: float, th: float, bxy: float, bth: float) -> np.int64:
    ix = np.int64(math.floor(x / bxy)) + 1048576
    iy = np.int64(math.floor(y / bxy)) + 1048576
    it = np.int64(math.floor(th / bth)) + 1024
    return (ix << 32) | (iy << 11) | it


@njit(cache=True, inline="always")
def _slot(table: np.ndarray, key: np.int64) -> int:
    """The slot of ``key`` in the open-addressing ``table`` (power-of-two size): where it is, or the empty slot
    where it goes."""
    mask = table.shape[0] - 1
    hh = (key * np.int64(-7046029254386353131)) >> np.int64(17)
    s = int(hh & mask)
    while table[s] != _EMPTY and table[s] != key:
        s = (s + 1) & mask
    return s


@njit(cache=True)
def kld_limit(k: int, err: float, z: float, n_min: int, n_max: int) -> int:
    """AMCL's ``pf_resample_limit``: the sample count for k occupied bins (see the module docstring)."""
    if k <= 1:
        return n_max
    a = 1.0
    b = 2.0 / (9.0 * (k - 1))
    c = math.sqrt(2.0 / (9.0 * (k - 1))) * z
    x = a - b + c
    n = int(math.ceil((k - 1) / (2.0 * err) * x * x * x))
    return min(max(n, n_min), n_max)


@njit(cache=True)
def kld_count(
    samples: np.ndarray, bxy: float, bth: float, err: float, z: float, n_min: int, n_max: int
) -> tuple[int, int]:
    """How many of ``samples`` (m, 3, in a random order) KLD sampling keeps: it takes them one by one and stops
    once their count exceeds the limit for the bins occupied so far (AMCL's loop). Returns (count, bins)."""
    m = samples.shape[0]
    size = 1
    while size < 2 * m + 2:
        size *= 2
    table = np.full(size, _EMPTY, dtype=np.int64)
    k = 0
    for t in range(m):
        key = _bin_key(samples[t, 0], samples[t, 1], samples[t, 2], bxy, bth)
        s = _slot(table, key)
        if table[s] == _EMPTY:
            table[s] = key
            k += 1
        if t + 1 >= n_max or t + 1 > kld_limit(k, err, z, n_min, n_max):
            return t + 1, k
    return m, k


@njit(cache=True)
def cluster_mean(
    particles: np.ndarray, weights: np.ndarray, bxy: float, bth: float, r_xy: float, r_th: float
) -> np.ndarray:
    """(x, y, theta, weight, std_xy, std_theta): the weighted mean of the particles within ``r_xy`` m and ``r_th``
    rad of the heaviest histogram bin's mean, the weight share they hold, and their spread."""
    n = particles.shape[0]
    size = 1
    while size < 2 * n + 2:
        size *= 2
    table = np.full(size, _EMPTY, dtype=np.int64)
    acc = np.zeros((size, 5))
    best = -1
    for k in range(n):
        key = _bin_key(particles[k, 0], particles[k, 1], particles[k, 2], bxy, bth)
        s = _slot(table, key)
        table[s] = key
        wk = weights[k]
        acc[s, 0] += wk
        acc[s, 1] += wk * particles[k, 0]
        acc[s, 2] += wk * particles[k, 1]
        acc[s, 3] += wk * math.cos(particles[k, 2])
        acc[s, 4] += wk * math.sin(particles[k, 2])
        if best < 0 or acc[s, 0] > acc[best, 0]:
            best = s
    out = np.zeros(6)
    if best < 0 or acc[best, 0] <= 0.0:
        return out
    cx = acc[best, 1] / acc[best, 0]
    cy = acc[best, 2] / acc[best, 0]
    ct = math.atan2(acc[best, 4], acc[best, 3])
    sw = 0.0
    sx = 0.0
    sy = 0.0
    sc = 0.0
    ss = 0.0
    for k in range(n):
        if (
            math.hypot(particles[k, 0] - cx, particles[k, 1] - cy) <= r_xy
            and abs(wrap_angle(particles[k, 2] - ct)) <= r_th
        ):
            wk = weights[k]
            sw += wk
            sx += wk * particles[k, 0]
            sy += wk * particles[k, 1]
            sc += wk * math.cos(particles[k, 2])
            ss += wk * math.sin(particles[k, 2])
    if sw <= 0.0:
        return out
    mx = sx / sw
    my = sy / sw
    mt = math.atan2(ss, sc)
    vxy = 0.0
    vt = 0.0
    for k in range(n):
        if (
            math.hypot(particles[k, 0] - cx, particles[k, 1] - cy) <= r_xy
            and abs(wrap_angle(particles[k, 2] - ct)) <= r_th
        ):
            wk = weights[k]
            vxy += wk * ((particles[k, 0] - mx) ** 2 + (particles[k, 1] - my) ** 2)
            vt += wk * wrap_angle(particles[k, 2] - mt) ** 2
    out[0] = mx
    out[1] = my
    out[2] = mt
    out[3] = sw
    out[4] = math.sqrt(vxy / sw)
    out[5] = math.sqrt(vt / sw)
    return out
