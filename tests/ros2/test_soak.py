"""``hybridnav soak`` on ROS 2: two minutes of goals, cancels, a kidnap and both process faults, end to end."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import time

import pytest

from extras_skip import require_extra

require_extra("ros2", "cyclonedds")


@pytest.mark.slow  # two minutes of wall clock, ~130 s
def test_a_two_minute_soak_with_a_kidnap_and_both_faults(domain: dict[str, str], tmp_path: pathlib.Path) -> None:
    """Every goal ends with a result and a reason; no process dies unasked or hangs; the simulator killed mid-goal:
    the navigator's commands are zero within its timeout + one period, it keeps running and serves the next goal;
    the navigator killed: the simulator's command timeout stops the robot and the new navigator takes the next
    goal; threads and descriptors stay flat; soak.json, soak.png and the one-line summary."""
    out = tmp_path / "soak"
    cmd = [sys.executable, "-m", "hybridnav.cli", "soak", "--minutes", "2", "--kidnap-every", "40", "--faults",
           "kill-sim", "kill-nav", "--out", str(out)]  # fmt: skip
    r = subprocess.run(cmd, env=domain, capture_output=True, text=True, timeout=420)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-3000:])
    assert r.stdout.strip().splitlines()[-1].startswith("soak 2.")
    assert " min left" in r.stderr  # progress, about once a minute
    data = json.loads((out / "soak.json").read_text())
    s = data["summary"]
    assert s["goals"] >= 5 and s["goals_without_result"] == 0 and s["node_deaths"] == 0 and s["hangs"] == 0
    assert all(g["status"] and g["reason"] for g in data["goals"])
    assert s["kidnaps"] >= 2 and s["success_rate"] is not None and s["success_rate"] >= 0.75, s
    faults = {f["fault"]: f for f in data["faults"]}
    assert set(faults) == {"kill-sim", "kill-nav"}
    for f in faults.values():
        assert f["ok"] and f["stopped_after_s"] <= f["deadline_s"] and f["next_goal"] == "succeeded", f
    assert faults["kill-sim"]["navigator_alive"]
    assert data["setup"]["starts"] == {"sim": 2, "navigator": 2}
    for name in ("sim", "navigator"):
        lo, hi = s["processes"][name]["threads_min_max"]
        assert hi - lo <= 1, (name, s["processes"][name])
    assert s["tick_samples"] > 500 and s["tick_p99_ms"] < 50.0
    rates = data["samples"][-1]["rates_hz"]
    assert rates["scan"] > 5 and rates["cmd_vel"] > 5 and rates["stats"] > 0.5
    assert (out / "soak.png").stat().st_size > 10_000


def test_a_second_navigator_on_the_same_topics_is_reported(domain: dict[str, str], tmp_path: pathlib.Path) -> None:
    """Two navigators on one /cmd_vel: each says so in its log (and in ~/stats), neither fights silently."""
    from dds_helpers import spawn, stop

    first = spawn(domain, tmp_path / "first.log", "ros2", "navigate", "-p", "method:=navigation")
    second = spawn(domain, tmp_path / "second.log", "ros2", "navigate", "-p", "method:=navigation")
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            logs = [(tmp_path / f"{n}.log").read_text() for n in ("first", "second")]
            if all("other publisher(s) on /cmd_vel" in t for t in logs):
                break
            time.sleep(0.5)
    finally:
        stop(first, second)
    for t in logs:
        assert "1 other publisher(s) on /cmd_vel (another navigator, a teleop?)" in t, t[-1500:]
