"""The classical navigator (A* + DWA on the costmap) in closed loop."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from hybridnav.eval.report import write_outputs
from hybridnav.eval.runner import evaluate
from hybridnav.eval.spec import RunSpec
from hybridnav.planning.localization import GroundTruthPose
from hybridnav.types import LaserScan, NavObservation, Pose2D
from hybridnav.world.registry import load_map


@pytest.mark.parametrize("map_name", ["map1", "map3"])
def test_classical_navigator_reaches_targets_with_noisy_localization(map_name: str, tmp_path: pathlib.Path) -> None:
    summary, records = evaluate(RunSpec.create("navigation", map_name, 12, 100, workers=2), progress=False)
    assert summary["episodes"] == 12
    assert summary["success_rate"] >= 0.8, summary
    assert 0 < summary["spl"] <= 1
    for key in (
        "success_rate",
        "collision_rate",
        "timeout_rate",
        "mean_reward",
        "mean_time_s",
        "mean_path_length_m",
        "spl",
    ):
        lo, hi = summary[key + "_ci95"]
        assert lo <= summary[key] <= hi
    # the same seeds give the same episodes
    again, _ = evaluate(RunSpec.create("navigation", map_name, 3, 100, workers=1), progress=False)
    assert [r.reward for r in records[:3]] == [pytest.approx(x) for x in [r.reward for r in _]]
    from hybridnav.world.registry import load_map

    written = write_outputs(summary, records, tmp_path / "out.json", load_map(map_name))
    data = json.loads((tmp_path / "out.json").read_text())
    assert data["method"] == "navigation" and data["map"] == map_name
    assert any(p.endswith(".png") for p in written) and (tmp_path / "out.md").read_text().startswith("| method")
    assert again["episodes"] == 3


def test_a_recovery_gives_way_to_the_dwa_when_a_moving_obstacle_is_coming() -> None:
    from hybridnav.navigation.classical import ClassicalConfig, ClassicalNavigator

    nav = ClassicalNavigator(load_map("map1"), ClassicalConfig(track_moving=False), GroundTruthPose())
    nav.reset((1.5, 1.5), rng=np.random.default_rng(0), start=Pose2D(-1.0, -1.0, 0.0))
    k = 360
    scan = LaserScan(np.full(k, np.inf), np.arange(k) * 2 * np.pi / k, 0.12, 3.5)  # nothing near
    obs = NavObservation(scan=scan, pose=Pose2D(-1.0, -1.0, 0.0))
    nav._start_recovery(obs.pose, "test")
    nav._start_recovery(obs.pose, "test")  # the second level: rotate in place, some 40 periods
    assert nav.mode == "recovery:rotate" and len(nav._recovery) > 10
    nav.dynamic = np.zeros((0, 5))
    nav.act(obs)
    assert nav._recovery and "recoveries_aborted" not in nav.stats  # nothing coming: it keeps rotating
    nav.dynamic = np.array([[-0.4, -1.0, -0.3, 0.0, 0.15]])  # 0.6 m ahead, coming at 0.3 m/s
    nav.act(obs)
    assert not nav._recovery and nav.stats["recoveries_aborted"] == 1 and nav.mode == "navigate"
