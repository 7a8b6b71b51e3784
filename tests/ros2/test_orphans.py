"""Commands that start processes on ROS 2 leave none behind: SIGTERM, SIGINT or SIGKILL mid-run, and every process
they had started is gone afterwards (the soak's simulator, navigator and SLAM node; the load bench's; the replay's)."""

from __future__ import annotations

import json
import pathlib
import signal

import pytest

from extras_skip import require_extra
from orphans import assert_no_orphans, signal_mid_run

require_extra("ros2", "cyclonedds")

INTEL = pathlib.Path(__file__).resolve().parents[1] / "data" / "slam" / "intel_excerpt.log.xz"


def test_sigterm_mid_soak_stops_every_process_and_writes_the_record(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    out = tmp_path / "soak"
    o = signal_mid_run(["soak", "--minutes", "10", "--slam", "--out", str(out)], domain, tmp_path / "soak.log",
                       children=3, after_s=8.0)  # fmt: skip
    assert_no_orphans(o)
    assert o.started >= 3  # the simulator, the SLAM node, the navigator
    data = json.loads((out / "soak.json").read_text())
    assert data["setup"]["interrupted"] and set(data["setup"]["processes"]) == {"sim", "slam", "navigator"}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_a_soak_interrupted_or_killed_leaves_no_process(
    sig: int, domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """SIGINT: the soak stops its processes itself; SIGKILL (the soak cannot act): the kernel's parent-death
    signal stops them."""
    o = signal_mid_run(["soak", "--minutes", "10", "--out", str(tmp_path / "soak")], domain, tmp_path / "soak.log",
                       children=2, sig=sig, settle_s=30.0)  # fmt: skip
    assert_no_orphans(o, sig)
    assert o.started >= 2


@pytest.mark.slow
def test_sigterm_mid_load_bench_or_replay_leaves_no_process(domain: dict[str, str], tmp_path: pathlib.Path) -> None:
    o = signal_mid_run(["bench", "load", "--seconds", "120", "--out", str(tmp_path / "load")], domain,
                       tmp_path / "load.log", children=2, after_s=5.0)  # fmt: skip
    assert_no_orphans(o)
    o = signal_mid_run(["bench", "slam-replay", str(INTEL), "--seconds", "300", "--out", str(tmp_path / "replay")],
                       domain, tmp_path / "replay.log", children=1, after_s=8.0)  # fmt: skip
    assert_no_orphans(o)
