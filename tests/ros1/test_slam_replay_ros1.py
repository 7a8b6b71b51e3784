"""``hybridnav bench slam-replay --ros 1``: 40 s of Intel's drive into ``ros slam`` on the replay's own roscore,
every scan taken (the checks of the ROS 2 test)."""

from __future__ import annotations

import os
import pathlib

import pytest
from ros1_helpers import needs_ros

from replay_helpers import replay_and_check


@needs_ros
@pytest.mark.slow  # 40 s of a drive at its rate, ~55 s
def test_forty_seconds_of_intel_over_ros1_every_scan_taken(tmp_path: pathlib.Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}  # the replay's own master
    replay_and_check(env, tmp_path / "replay", 1)
