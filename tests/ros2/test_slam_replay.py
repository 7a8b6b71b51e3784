"""``hybridnav bench slam-replay`` over DDS: 40 s of Intel's drive into the live SLAM node, every scan taken."""

from __future__ import annotations

import pathlib

import pytest

from extras_skip import require_extra
from replay_helpers import replay_and_check

require_extra("ros2", "cyclonedds")


@pytest.mark.slow  # 40 s of a drive at its rate, ~55 s
def test_forty_seconds_of_intel_over_dds_every_scan_taken(domain: dict[str, str], tmp_path: pathlib.Path) -> None:
    replay_and_check(domain, tmp_path / "replay", 2)
