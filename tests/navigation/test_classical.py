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


def test_body_aware_recoveries_back_a_long_body_out_instead_of_turning_it_into_a_wall() -> None:
    """The Jackal 0.25 m from a wall ahead: turning in place would sweep its corners (0.31 m out) into the wall.
    The plain recoveries rotate it anyway; the body-aware ones back it up, checking only the space behind it."""
    from dataclasses import replace

    from hybridnav.navigation.classical import ClassicalConfig, ClassicalNavigator
    from hybridnav.planning.outline import rear_half
    from hybridnav.robot import robot_profile
    from hybridnav.world.maps import Box, WorldMap

    world = WorldMap("wall", (-3.0, -3.0, 3.0, 3.0), boxes=(Box((0.5, 0.0), (0.2, 3.0)),))
    jackal = robot_profile("jackal")
    pose = Pose2D(0.4 - 0.25, 0.0, 0.0)  # the wall's face at x 0.4, the body's front at 0.229
    modes = {}
    for aware in (False, True):
        nav = ClassicalNavigator(world, ClassicalConfig(body_aware_recoveries=aware), GroundTruthPose(), jackal)
        nav.reset((-2.0, 0.0), start=pose)
        nav._recovery_level = 1  # the next recovery is the turn
        first = nav._start_recovery(pose, "test")
        modes[aware] = (nav.mode, first)
    assert modes[False][0] == "recovery:rotate" and modes[False][1].w > 0
    assert modes[True][0] == "recovery:back_up" and modes[True][1].v < 0  # free behind: it backs away
    # the rear half of a rectangle, closed across its middle
    rect = np.array([[1.0, -0.5], [1.0, 0.5], [-1.0, 0.5], [-1.0, -0.5]])
    assert rear_half(rect).tolist() == [[0.0, 0.5], [-1.0, 0.5], [-1.0, -0.5], [0.0, -0.5]]
    assert len(rear_half(np.zeros((0, 2)))) == 0
    # a body with room to turn still turns
    nav = ClassicalNavigator(world, ClassicalConfig(body_aware_recoveries=True), GroundTruthPose(), jackal)
    far = Pose2D(-1.0, 0.0, 0.0)
    nav.reset((-2.0, 1.0), start=far)
    nav._recovery_level = 1
    nav._start_recovery(far, "test")
    assert nav.mode == "recovery:rotate"
    assert replace(ClassicalConfig()).body_aware_recoveries is False  # the published figures' recoveries


def test_without_standstill_the_dwa_scores_every_other_motion_alike_and_never_stands_still() -> None:
    from hybridnav.planning.costmap import Costmap, CostmapConfig
    from hybridnav.planning.dwa import DWAConfig, DWAPlanner
    from hybridnav.types import Twist
    from hybridnav.world.maps import Box, WorldMap

    world = WorldMap("open", (-3.0, -3.0, 3.0, 3.0), boxes=(Box((2.5, 2.5), (0.2, 0.2)),))
    cm = Costmap.from_world(world, CostmapConfig(inflation_radius_m=0.3))
    path = np.array([[0.0, 0.0], [0.0, 2.0]])  # to the left: the robot faces +x
    pose = Pose2D(0.0, 0.0, 0.0)
    still_ok = DWAPlanner(DWAConfig(allow_standstill=True)).command(pose, Twist(0, 0), path, cm)
    no_still = DWAPlanner(DWAConfig(allow_standstill=False)).command(pose, Twist(0, 0), path, cm)
    vs, ws = still_ok.vs, still_ok.ws
    still = np.flatnonzero((np.abs(vs) < 1e-9)[:, None] & (np.abs(ws) < 1e-9)[None, :])
    assert len(still) == 1 and still_ok.costs[still[0]] >= 0 and no_still.costs[still[0]] == -1.0
    others = np.ones(len(still_ok.costs), dtype=bool)
    others[still] = False
    assert np.array_equal(still_ok.costs[others], no_still.costs[others])
    assert no_still.twist is not None and (abs(no_still.twist.v) > 1e-9 or abs(no_still.twist.w) > 1e-9)
