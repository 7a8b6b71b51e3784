"""``hybridnav bench evaluate``: the CPU cost of a control step, its parts, against one inference."""

from __future__ import annotations

import pytest


def test_bench_evaluate_reports_the_cost_per_step_and_its_parts() -> None:
    from hybridnav.bench.evaluate import bench_evaluate

    recs = bench_evaluate(methods=("navigation",), episodes=2, workers=1, profile=1)
    ref, ev, prof = recs
    assert ref["what"] == "inference" and ref["median_ms"] > 0
    assert ev["what"] == "evaluate" and ev["steps"] > 0 and ev["detector"] == "none"
    # the ratio is to the mean of the inference measured before the run and after it
    assert ev["inference_ms"] == pytest.approx(0.5 * (ref["median_ms"] + ev["inference_after_ms"]))
    assert ev["ratio_to_inference"] == pytest.approx(ev["cpu_ms_per_step"] / ev["inference_ms"])
    parts = prof["ms_per_step"]
    assert prof["steps"] > 0 and parts["DWA"] > 0 and parts["costmap"] > 0 and "inference (onnxruntime)" not in parts
    assert prof["total_ms_per_step"] == pytest.approx(sum(parts.values()))
