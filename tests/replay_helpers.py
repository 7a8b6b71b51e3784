"""The SLAM replay's checks, shared by its ROS 1 and ROS 2 tests."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
from typing import Any

LOG = pathlib.Path(__file__).resolve().parent / "data" / "slam" / "intel_excerpt.log.xz"


def replay_and_check(env: dict[str, str], out: pathlib.Path, ros: int) -> dict[str, Any]:
    """Replay 40 s of Intel's excerpt at its recorded rate over ROS ``ros``: every scan sent is taken, none dropped or
    lost, maps go out within 0.5 s, memory is sampled, the files are written. Returns the record."""
    cmd = [sys.executable, "-m", "hybridnav.cli", "bench", "slam-replay", str(LOG), "--rate", "1", "--seconds", "40",
           "--map-update-interval", "2", "--ros", str(ros), "--out", str(out)]  # fmt: skip
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-3000:])
    rec = json.loads((out / "replay.json").read_text())
    s = rec["summary"]
    assert rec["setup"]["ros"] == ros and s["sent"] > 150, s
    assert s["taken"] == s["sent"] and s["dropped_late"] == 0 and s["lost"] == 0, s
    assert s["keyframes"] >= 5 and s["maps"] >= 5 and s["render_max_ms"] < 500, s
    assert s["rss_first_mb"] and s["rss_last_mb"], s
    assert r.stdout.strip().splitlines()[-1].startswith(f"slam replay: {s['sent']} scans sent, {s['sent']} taken")
    for name in ("replay.md", "replay.png", "map/map.yaml"):
        assert (out / name).stat().st_size > 0, name
    return rec
