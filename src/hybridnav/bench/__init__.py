"""Benchmarks behind ``hybridnav bench``."""

from __future__ import annotations

import statistics
from collections.abc import Sequence


def timing_ms(seconds: Sequence[float]) -> dict[str, float]:
    """Median, 95th percentile and maximum (ms) of durations given in seconds (at least one)."""
    t = sorted(seconds)
    return {
        "median_ms": 1e3 * statistics.median(t),
        "p95_ms": 1e3 * t[int(0.95 * (len(t) - 1))],
        "max_ms": 1e3 * t[-1],
    }
