"""A soak's bookkeeping: goals on reachable free points, process samples, the summary's figures."""

from __future__ import annotations

import os

import numpy as np
import pytest

from hybridnav.node.soak import ENDED, FAULTED, GoalRecord, GoalSampler, SoakLog, proc_sample, summarize
from hybridnav.planning.costmap import Costmap
from hybridnav.world.maps import OccupancyGrid, grid_world


def _two_rooms() -> GoalSampler:
    """A 4 x 2 m grid of two closed rooms side by side (a wall between them)."""
    data = np.zeros((40, 80), dtype=np.int8)
    data[[0, -1], :] = 100
    data[:, [0, 39, 40, -1]] = 100
    return GoalSampler(grid_world(OccupancyGrid(data, 0.05, (0.0, 0.0, 0.0)), "rooms"), min_m=0.3, max_m=5.0)


def test_goals_are_free_reachable_and_away_from_what_to_avoid() -> None:
    sampler = _two_rooms()
    cm: Costmap = sampler.costmap
    rng = np.random.default_rng(0)
    for _ in range(50):
        x, y = sampler.sample(rng, (1.0, 1.0), [(1.5, 1.0, 0.3)]) or (np.nan, np.nan)
        assert x < 2.0, "the other room cannot be reached"
        assert np.hypot(x - 1.5, y - 1.0) > 0.3
        j, i = cm.world_to_cell(x, y)
        assert sampler.free[j, i] and cm.cost[j, i] < 253
    assert sampler.sample(rng, (9.0, 9.0), []) is None  # off the map


def test_a_process_sample_is_this_process() -> None:
    s = proc_sample(os.getpid())
    assert s is not None and s["rss_mb"] > 1 and s["threads"] >= 1 and s["fds"] >= 3 and s["cpu_s"] > 0
    assert proc_sample(2**22 + 7) is None


def test_the_summary_counts_what_the_issue_asks_for() -> None:
    log = SoakLog()
    plans = [("go", "succeeded", "succeeded"), ("go", "aborted", "no path"), ("cancel", "canceled", "midway"),
             ("go", "canceled", ENDED), ("go", "aborted", FAULTED), ("preempt", "aborted", "preempted"),
             ("go", "succeeded", "succeeded"), ("go", "", "")]  # fmt: skip
    for k, (plan, status, reason) in enumerate(plans):
        log.goals.append(GoalRecord(k, 0.0, 0.0, plan, float(k), status=status, reason=reason, final_error_m=0.3))
    log.goals[6].final_error_m = 0.9  # succeeded by the estimate, 0.9 m off by the true pose
    for t, rss in ((0.0, 100.0), (20.0, 110.0), (40.0, 115.5), (60.0, 121.0)):
        log.samples.append({"t": t, "procs": {"nav": {"rss_mb": rss, "threads": 9, "fds": 10, "cpu_s": t}}})
    log.ticks = [(float(k), float(k % 100)) for k in range(1000)]
    log.event(3.0, "death", "sim")
    s = summarize(log, 120.0, ["nav"])
    assert (s["goals"], s["goals_without_result"], s["node_deaths"], s["hangs"]) == (8, 1, 1, 0)
    # go goals with a result, less the one the end cut and the one a fault killed: 2 of 3 succeeded
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["success_rate_true"] == pytest.approx(1 / 3) and s["false_successes"] == 1
    # memory after the first sixth of 120 s (20 s): 110 -> 121 MB
    assert s["rss_growth_after_s"] == 20.0 and s["rss_growth"]["nav"] == pytest.approx(0.1)
    assert s["processes"]["nav"]["threads_min_max"] == [9, 9]
    assert s["tick_p99_ms"] == 99.0 and s["tick_max_ms"] == 99.0 and s["tick_p50_ms"] == 50.0


def test_a_robot_parked_near_a_wall_still_gets_goals() -> None:
    """Parked 0.15 m from a wall (nearer than a goal may be): the goals are the free points of its room."""
    sampler = _two_rooms()
    rng = np.random.default_rng(1)
    goals = [sampler.sample(rng, (1.0, 0.2), []) for _ in range(20)]
    assert all(g is not None and g[0] < 2.0 for g in goals)


def test_the_stop_after_a_fault_is_timed_from_the_last_input() -> None:
    from hybridnav.node.soak_faults import last_before, stopped_after

    log = [(9.9, 0.2, 0.0), (10.2, 0.2, 0.1), (10.45, 0.0, 0.0), (10.5, 0.1, 0.0), (10.55, 0.0, 0.0), (10.7, 0.0, 0.0)]
    stop, n = stopped_after(log, 10.0, last_before([9.5, 9.95, 10.3], 10.0))
    assert n == 5 and stop == pytest.approx(10.55 - 9.95)
    assert stopped_after([(10.1, 0.1, 0.0)], 10.0) == (None, 1)  # still moving: not stopped
