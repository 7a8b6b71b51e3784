"""The paper's Table 1: the benchmark's tables, figures and columns."""

from __future__ import annotations

from extras_skip import needs_extra


def test_benchmark_writes_table1_with_the_papers_numbers(tmp_path: object) -> None:
    import json
    import pathlib

    from hybridnav.experiments.table1 import PAPER_TABLE1, benchmark

    out = pathlib.Path(str(tmp_path))
    summaries = benchmark(out, maps=["map1"], episodes=2, seed=3, workers=1, progress=False)
    assert [s["method"] for s in summaries] == ["sac", "navigation", "sac_bc", "bc", "hybrid"]
    assert all(s["episodes"] == 2 and s["seed"] == 3 for s in summaries)
    md = (out / "table1.md").read_text()
    for meth, paper in PAPER_TABLE1["map1"].items():
        assert f"({paper})" in md, meth
    assert json.loads((out / "results.json").read_text())[1]["pose_source"] == "noisy"
    for name in ("results.csv", "bars.png", "trajectories_map1.png"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "results.csv").read_text().splitlines()) == 6


@needs_extra("detect")
def test_the_benchmark_adds_a_hybrid_column_per_further_detector(tmp_path: object) -> None:
    import pathlib

    from hybridnav.experiments.table1 import benchmark

    out = pathlib.Path(str(tmp_path))
    summaries = benchmark(
        out, maps=["map1"], methods=["hybrid"], episodes=2, workers=1, progress=False, detectors=["threshold", "onnx"]
    )
    assert [(s["column"], s["detector"]) for s in summaries] == [("hybrid", "threshold"), ("hybrid [onnx]", "onnx")]
    md = (out / "table1.md").read_text()
    assert "Navigation with SAC (ours) [onnx]" in md and "| hybrid [onnx] | map1 |" in md
