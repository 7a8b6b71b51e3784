"""``hybridnav soak --ros 1``: the ROS 2 soak's mission over a roscore of its own and move_base's action, end to
end, with a kidnap and both process faults."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest
from ros1_helpers import needs_ros


@needs_ros
@pytest.mark.slow  # ~100 s of wall clock
def test_a_ros1_soak_with_a_kidnap_and_both_faults(tmp_path: pathlib.Path) -> None:
    """Every goal ends with a result and a reason, no node dies unasked or hangs; after each fault the robot is
    stopped within the deadline and the next goal succeeds; the soak ran on a roscore of its own."""
    out = tmp_path / "soak"
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}  # the soak's own master, not the tests'
    cmd = [sys.executable, "-m", "hybridnav.cli", "soak", "--ros", "1", "--minutes", "1.5", "--kidnap-every", "25",
           "--faults", "kill-sim", "kill-nav", "--out", str(out)]  # fmt: skip
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=360)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-3000:])
    assert r.stdout.strip().splitlines()[-1].startswith("soak 1.")
    assert " min left" in r.stderr  # progress, about once a minute
    data = json.loads((out / "soak.json").read_text())
    s = data["summary"]
    assert data["setup"]["ros"] == 1
    assert s["goals"] >= 4 and s["goals_without_result"] == 0 and s["node_deaths"] == 0 and s["hangs"] == 0, s
    assert all(g["status"] and g["reason"] for g in data["goals"])
    assert s["kidnaps"] >= 1 and s["success_rate"] is not None and s["success_rate"] >= 0.75, s
    faults = {f["fault"]: f for f in data["faults"]}
    assert set(faults) == {"kill-sim", "kill-nav"}
    for f in faults.values():
        assert f["ok"] and f["next_goal"] == "succeeded", f
    assert data["setup"]["starts"] == {"sim": 2, "navigator": 2}
    assert s["tick_samples"] > 200
    assert (out / "soak.png").stat().st_size > 10_000
    assert "started roslaunch server" in (out / "roscore.log").read_text()
