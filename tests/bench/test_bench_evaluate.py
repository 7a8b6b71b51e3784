"""``hybridnav bench evaluate``: the CPU cost of a control step, its parts, against one inference."""

from __future__ import annotations

import pytest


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
