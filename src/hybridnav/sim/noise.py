"""Counter-based random numbers (splitmix64), compiled: the same (key, counter) always gives the same number, so N
robots in one vector env draw exactly what N single envs with the same seeds draw, without a Python loop per robot."""

from __future__ import annotations

import math
from typing import Any

from numba import njit, uint64


@njit(cache=True, inline="always")
def mix64(key: Any, counter: Any) -> Any:
    """splitmix64 finaliser of ``key ^ counter * golden``; uint64 in, uint64 out."""
    z = uint64(key) ^ (uint64(counter) * uint64(0x9E3779B97F4A7C15))
    z = (z ^ (z >> uint64(30))) * uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> uint64(27))) * uint64(0x94D049BB133111EB)
    return z ^ (z >> uint64(31))


@njit(cache=True, inline="always")
def uniform01(key: Any, counter: Any) -> float:
    """Uniform in (0, 1) from the top 53 bits of ``mix64``."""
    u: float = ((mix64(key, counter) >> uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)
    return u


@njit(cache=True, inline="always")
def normal01(key: Any, counter: Any) -> float:
    """Standard normal by Box-Muller from two uniforms at counters 2c and 2c+1."""
    c2 = uint64(counter) * uint64(2)
    u1 = uniform01(key, c2)
    u2 = uniform01(key, c2 + uint64(1))
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, inline="always")
def stream_key(key: Any, stream: Any, index: Any) -> Any:
    """Derive an independent key for (stream, index), e.g. (LIDAR_STREAM, step)."""
    return mix64(mix64(key, stream), index)
