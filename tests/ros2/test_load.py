"""``hybridnav bench load``: a 40 Hz, 1,440-beam LiDAR and a 30 Hz 640 x 480 camera into the ROS 2 navigator, with
bursts of held-back scans and a halved scan rate: it keeps commanding, drops the stale scans of a burst instead of
working through them (counted, in its stats, and said), says when the rate falls and when it comes back, and the
scans' age does not grow."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import pytest

from extras_skip import require_extra

require_extra("ros2", "cyclonedds")


@pytest.mark.slow  # 30 s of load, ~45 s
def test_the_navigator_under_load_drops_stale_scans_says_so_and_keeps_commanding(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    out = tmp_path / "load"
    cmd = [sys.executable, "-m", "hybridnav.cli", "bench", "load", "--seconds", "30", "--window", "5",
           "--burst-every", "4", "--out", str(out)]  # fmt: skip
    r = subprocess.run(cmd, env=domain, capture_output=True, text=True, timeout=420)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().startswith("load: commands >=")
    rec = json.loads((out / "load.json").read_text())
    s, windows = rec["summary"], rec["windows"]
    assert len(windows) >= 5 and s["bursts"] >= 4 and s["burst_scans"] >= 4 * 5, s
    # a command on (nearly) every scan the navigator gets: more than its 10 Hz timer, through the halved third too
    for w in windows:
        assert w["rates_hz"]["cmd_vel"] > 10.0 and w["rates_hz"]["scan"] > 15.0, w
        assert w["latency_ms"]["n"] > 50, w
    # the held-back scans of each burst: most dropped as stale, none queued behind the others
    assert s["dropped"].get("/load/scan", 0) >= s["burst_scans"] // 2, s
    assert s["said"]["dropped_stale"] >= 1 and s["said"]["rate_fell"] >= 1 and s["said"]["rate_rose"] >= 1, s
    ages = [w["scan_age_ms"]["median"] for w in windows]
    assert max(ages) < 100.0, ages  # a queue would age every scan behind it
    assert (out / "load.md").read_text().startswith("# Load: 40 Hz x 1440 beams, 30 Hz 640 x 480 camera")
    assert (out / "load.png").stat().st_size > 10_000
