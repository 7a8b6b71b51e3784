"""``hybridnav bench localization``: the AMCL update timed against its reference on the same case."""

from __future__ import annotations

import pytest


def test_the_update_benchmark_times_the_filter_and_its_reference_on_the_same_case() -> None:
    from hybridnav.bench.localization import bench_update

    rec = bench_update(particles=300, repeats=3, reference_repeats=1)
    assert rec["case"] == "update" and rec["particles"] == 300 and rec["beams"] == 60
    assert rec["median_update_ms"] > 0 and rec["reference_median_update_ms"] > 0
    assert rec["speedup"] == pytest.approx(rec["reference_median_update_ms"] / rec["median_update_ms"])
