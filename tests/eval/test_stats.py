"""The evaluation's statistics: Wilson, mean and bootstrap intervals; summaries of episode records."""

from __future__ import annotations

import numpy as np
import pytest

from hybridnav.eval.runner import EpisodeRecord
from hybridnav.eval.stats import bootstrap_interval, mean_interval, summarize, wilson_interval


def test_wilson_and_mean_intervals() -> None:
    lo, hi = wilson_interval(198, 200)
    assert lo < 0.99 < hi and hi <= 1.0 and lo == pytest.approx(0.9643, abs=1e-3)
    m, (a, b) = mean_interval([1.0, 2.0, 3.0, 4.0])
    assert m == 2.5 and (a, b) == pytest.approx((2.5 - 3.182 * 1.2910 / 2, 2.5 + 3.182 * 1.2910 / 2), abs=1e-3)


def test_bootstrap_intervals_stay_in_the_range_of_the_quantity() -> None:
    # three successes, one slow: the t interval of the mean goes below zero, the bootstrap one cannot
    times = [3.0, 4.0, 40.0]
    assert mean_interval(times)[1][0] < 0
    m, (lo, hi) = bootstrap_interval(times)
    assert m == pytest.approx(47 / 3) and 3.0 <= lo < m < hi <= 40.0
    assert bootstrap_interval(times) == (m, (lo, hi))  # seeded
    assert bootstrap_interval([5.0]) == (5.0, (5.0, 5.0)) and bootstrap_interval([2.0, 2.0]) == (2.0, (2.0, 2.0))
    # on many samples it agrees with the t interval
    x = np.random.default_rng(1).normal(10.0, 2.0, 400)
    _, (tlo, thi) = mean_interval(x)
    _, (blo, bhi) = bootstrap_interval(x)
    assert blo == pytest.approx(tlo, abs=0.05) and bhi == pytest.approx(thi, abs=0.05)
    # the summary says how many episodes each mean is over
    recs = [
        EpisodeRecord(i, i, i < 3, False, i >= 3, 1.0, 10, 5.0 * (i + 1), 1.0, 1.0, 0.5, [0, 0, 0], [1, 1])
        for i in range(6)
    ]
    s = summarize("navigation", "map1", recs)
    assert (s["mean_time_s_n"], s["mean_reward_n"]) == (3, 6) and s["mean_time_s_ci95"][0] >= 5.0


def test_summary_from_records_counts_outcomes() -> None:
    recs = [
        EpisodeRecord(i, i, i < 8, i == 8, i == 9, 10.0 * i, 10, 1.0, 1.0, 1.0, 0.5, [0, 0, 0], [1, 1])
        for i in range(10)
    ]
    s = summarize("navigation", "map1", recs)
    assert (s["success_rate"], s["collision_rate"], s["timeout_rate"]) == (0.8, 0.1, 0.1)
    assert s["mean_reward"] == 45.0 and s["spl"] == 0.5
