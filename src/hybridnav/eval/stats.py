"""Statistics of evaluated episodes: rates with Wilson intervals, means with percentile-bootstrap intervals (which
stay within the range of the data: a time to goal never gets a negative bound), the evaluate summary."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np


class Episode(Protocol):
    """What the statistics read of an episode (:class:`~hybridnav.eval.runner.EpisodeRecord`)."""

    success: bool
    collision: bool
    timeout: bool
    reward: float
    time_s: float
    path_length_m: float
    spl: float


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for a proportion k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


#: Student's t 0.975 quantiles for 1..30 degrees of freedom
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip


def mean_interval(x: Sequence[float]) -> tuple[float, tuple[float, float]]:
    """Mean and its t-based 95% interval (NaN when empty)."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return math.nan, (math.nan, math.nan)
    m = float(a.mean())
    if a.size == 1:
        return m, (m, m)
    t = _T975[a.size - 2] if a.size - 1 <= len(_T975) else 1.959963984540054 + 2.4 / (a.size - 1)
    half = t * float(a.std(ddof=1)) / math.sqrt(a.size)
    return m, (m - half, m + half)


#: resamples of the percentile bootstrap (seeded: the same records give the same interval)
BOOTSTRAP_RESAMPLES = 4000


def bootstrap_interval(
    x: Sequence[float], resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0
) -> tuple[float, tuple[float, float]]:
    """Mean and its 95% percentile-bootstrap interval (NaN when empty; the value itself for one sample). The
    bounds are means of resamples, so they lie within [min(x), max(x)]."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return math.nan, (math.nan, math.nan)
    m = float(a.mean())
    if a.size == 1 or float(a.min()) == float(a.max()):
        return m, (m, m)
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, a.size, size=(resamples, a.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return m, (float(lo), float(hi))


def summarize(
    method: str, map_name: str, records: Sequence[Episode], extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The evaluate JSON: one object with each metric, its ``<name>_ci95`` and its ``<name>_n`` (episodes it
    averages over).

    Rates (success, collision, timeout) over all episodes, with Wilson intervals; mean reward and SPL over all
    episodes; time to goal and path length over the successful ones, with percentile-bootstrap intervals."""
    n = len(records)
    out: dict[str, Any] = {"method": method, "map": map_name, "episodes": n}
    for name, flag in (("success_rate", "success"), ("collision_rate", "collision"), ("timeout_rate", "timeout")):
        k = sum(bool(getattr(r, flag)) for r in records)
        out[name] = k / n if n else math.nan
        out[name + "_ci95"] = list(wilson_interval(k, n))
    ok = [r for r in records if r.success]
    for name, vals in (
        ("mean_reward", [r.reward for r in records]),
        ("mean_time_s", [r.time_s for r in ok]),
        ("mean_path_length_m", [r.path_length_m for r in ok]),
        ("spl", [r.spl for r in records]),
    ):
        m, ci = bootstrap_interval(vals)
        out[name] = m
        out[name + "_ci95"] = list(ci)
        out[name + "_n"] = len(vals)
    if extra:
        out.update(extra)
    return out
