"""``hybridnav bench evaluate``: the CPU cost of a control step, its parts, against one inference."""

from __future__ import annotations

import pytest


@pytest.mark.slow  # ~70 s
def test_bench_evaluate_reports_the_cost_per_step_and_its_parts() -> None:
    from hybridnav.bench.evaluate import bench_evaluate

    recs = bench_evaluate(methods=("navigation",), episodes=4, workers=1, profile=1)
    ref, ev, prof = recs
    assert ref["what"] == "inference" and 0 < ref["p10_ms"] <= ref["median_ms"] and ref["threads"] == 1
    assert ev["what"] == "evaluate" and ev["detector"] == "none" and ev["short_episodes"] == 1
    # the marginal cost: the 4-episode run less its first episode
    assert 0 < ev["marginal_steps"] < ev["steps"] and ev["cpu_ms_per_step"] > 0 and ev["start_up_cpu_s"] > -1.0
    # the ratio is to the mean of the yardstick measured before the runs and after them
    assert ev["inference_ms"] == pytest.approx(0.5 * (ref["p10_ms"] + ev["inference_after_ms"]))
    assert ev["ratio_to_inference"] == pytest.approx(ev["cpu_ms_per_step"] / ev["inference_ms"])
    parts = prof["ms_per_step"]
    assert prof["steps"] > 0 and parts["DWA"] > 0 and parts["costmap"] > 0 and "inference (onnxruntime)" not in parts
    assert prof["total_ms_per_step"] == pytest.approx(sum(parts.values()))


def test_a_library_function_s_time_goes_to_its_callers_parts_by_call_site_time() -> None:
    """numpy's reduction called by DWA for 3 s and by the costmap for 1 s splits 3:1; a cycle of library calls
    (a -> b -> a) ends; every second is counted once."""
    from types import SimpleNamespace

    from hybridnav.bench.evaluate import OTHER, profile_parts

    dwa = ("src/hybridnav/planning/dwa.py", 1, "score")
    cost = ("src/hybridnav/planning/costmap.py", 1, "inflate")
    red = ("~", 0, "<method 'reduce' of 'numpy.ufunc' objects>")
    lib_a, lib_b = ("numpy/a.py", 1, "a"), ("numpy/b.py", 1, "b")
    stats = {  # func: (calls, primitive calls, tottime, cumtime, {caller: (nc, cc, tottime, cumtime)})
        dwa: (1, 1, 1.0, 4.0, {}),
        cost: (1, 1, 0.5, 1.5, {}),
        red: (4, 4, 2.0, 2.0, {dwa: (3, 3, 1.5, 1.5), cost: (1, 1, 0.5, 0.5)}),
        lib_a: (1, 1, 0.25, 0.5, {lib_b: (1, 1, 0.25, 0.25), cost: (1, 1, 0.25, 0.25)}),
        lib_b: (1, 1, 0.25, 0.25, {lib_a: (1, 1, 0.25, 0.25)}),
    }
    parts = profile_parts(SimpleNamespace(stats=stats), steps=1000)  # type: ignore[arg-type]
    assert parts["DWA"] == pytest.approx(1.0 + 1.5)  # ms per step: seconds x 1000 / 1000 steps
    assert parts["costmap"] + parts.get(OTHER, 0.0) == pytest.approx(0.5 + 0.5 + 0.5)
    assert parts["costmap"] >= 0.5 + 0.5
    assert sum(parts.values()) == pytest.approx(4.0)
