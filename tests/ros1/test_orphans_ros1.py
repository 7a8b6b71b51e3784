"""Commands that start processes on ROS 1 leave none behind: a SIGTERM mid-run, and every process they had started
(the roscore of their own with its master and rosout, the simulator, the navigator, the SLAM node) is gone."""

from __future__ import annotations

import os
import pathlib

import pytest
from ros1_helpers import needs_ros

from orphans import assert_no_orphans, signal_mid_run

INTEL = pathlib.Path(__file__).resolve().parents[1] / "data" / "slam" / "intel_excerpt.log.xz"


@needs_ros
def test_sigterm_mid_soak_on_ros1_stops_its_roscore_and_nodes(tmp_path: pathlib.Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}  # the soak's own master, not ours
    o = signal_mid_run(["soak", "--ros", "1", "--minutes", "10", "--out", str(tmp_path / "soak")], env,
                       tmp_path / "soak.log", children=5, after_s=5.0)  # fmt: skip
    assert_no_orphans(o)
    assert o.started >= 5  # roscore, rosmaster, rosout, the simulator, the navigator


@pytest.mark.slow  # ~14 s
@needs_ros
def test_sigterm_mid_replay_on_ros1_stops_its_roscore_and_the_slam_node(tmp_path: pathlib.Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    args = ["bench", "slam-replay", str(INTEL), "--ros", "1", "--seconds", "300", "--out", str(tmp_path / "replay")]
    o = signal_mid_run(args, env, tmp_path / "replay.log", children=4, after_s=8.0)
    assert_no_orphans(o)
