"""The navigator node on inputs a robot's day brings, without a middleware: a scan rate that halves or bursts,
frames that are wrong, stale inputs dropped by the transport; each said (a warning) and answered with a safe
command."""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from hybridnav.node import checks
from hybridnav.node.node import NavigatorNode
from hybridnav.node.params import NodeParams
from hybridnav.types import Pose2D, Twist


class Recorder:
    """A :class:`~hybridnav.node.node.Transport` that keeps what the node publishes and says; the clock is set."""

    def __init__(self) -> None:
        self.t = 0.0
        self.cmds: list[Twist] = []
        self.warnings: list[str] = []
        self.stats_out: list[dict[str, Any]] = []
        self.drops: dict[str, int] = {}

    def now(self) -> float:
        return self.t

    def subscribe(self, topic: str, kind: str, callback: Any) -> None: ...

    def cmd(self, cmd: Twist) -> None:
        self.cmds.append(cmd)

    def mode(self, text: str) -> None: ...

    def path(self, points: Any, stamp: float) -> None: ...

    def map_to_odom(self, tf: Pose2D, stamp: float) -> None: ...

    def stats(self, text: str) -> None:
        self.stats_out.append(json.loads(text))

    def dropped(self) -> dict[str, int]:
        return dict(self.drops)

    def other_publishers(self, topic: str) -> int:
        return 0

    def info(self, text: str) -> None: ...

    def warn(self, text: str) -> None:
        self.warnings.append(text)


def _stamp(t: float) -> Any:
    return SimpleNamespace(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def _scan(t: float, frame: str = "base_scan") -> Any:
    n = 360
    return SimpleNamespace(
        header=SimpleNamespace(stamp=_stamp(t), frame_id=frame), angle_min=0.0, angle_increment=2 * np.pi / n,
        angle_max=2 * np.pi * (n - 1) / n, range_min=0.12, range_max=3.5, ranges=[2.0] * n,
    )  # fmt: skip


def _odom(t: float, frame: str = "odom", child: str = "base_footprint") -> Any:
    pose = SimpleNamespace(position=SimpleNamespace(x=-1.5, y=-1.5, z=0.0),
                           orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0))  # fmt: skip
    zero = SimpleNamespace(x=0.0, y=0.0, z=0.0)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=_stamp(t), frame_id=frame), child_frame_id=child,
        pose=SimpleNamespace(pose=pose), twist=SimpleNamespace(twist=SimpleNamespace(linear=zero, angular=zero)),
    )  # fmt: skip


def _node(**kw: Any) -> tuple[NavigatorNode, Recorder]:
    tr = Recorder()
    node = NavigatorNode(NodeParams(method="navigation", world="map2", publish_on_scan=True, **kw), tr)
    node.core.on_goal(1.5, 1.5)
    return node, tr


def test_a_scan_rate_that_halves_and_comes_back_is_said_once_each_way() -> None:
    c = checks.InputChecks(0.22, 2.84)
    said = [(t, c.scan_rate(t)) for t in np.arange(0.0, 4.0, 0.025)]  # 40 Hz
    said += [(t, c.scan_rate(t)) for t in np.arange(4.0, 10.0, 0.05)]  # 20 Hz
    said += [(t, c.scan_rate(t)) for t in np.arange(10.0, 14.0, 0.025)]  # 40 Hz again
    notes = [(t, s) for t, s in said if s is not None]
    assert len(notes) == 2, notes
    (t1, fell), (t2, rose) = notes
    assert 4.0 < t1 < 7.0 and "fell from 40.0 Hz to 2" in fell
    assert 10.0 < t2 < 13.0 and "rose from 2" in rose and "to 4" in rose


def test_a_steady_or_jittery_rate_and_a_gap_are_not_a_rate_change() -> None:
    rng = np.random.default_rng(0)
    c = checks.InputChecks(0.22, 2.84)
    t = np.cumsum(rng.uniform(0.07, 0.13, 300))  # 10 Hz +- 30 %
    t = np.concatenate([t, t[-1] + 5.0 + np.arange(0.0, 5.0, 0.1)])  # a 5 s gap (the watchdog's), then 10 Hz
    # then holds of 0.5 s every 4 s (a network hiccup), each followed by the held scans at once
    for _ in range(4):
        t0 = t[-1]
        t = np.concatenate([t, t0 + 0.5 + np.zeros(5), t0 + 0.5 + np.arange(0.1, 3.5, 0.1)])
    assert [s for s in map(c.scan_rate, t) if s is not None] == []


def test_frames_in_the_world_are_dropped_and_a_missing_frame_is_said() -> None:
    assert checks.scan_frame("base_scan", "map") == (None, False)
    why, drop = checks.scan_frame("map", "map")
    assert drop and "world-fixed frame 'map'" in why
    assert checks.scan_frame("/odom", "map")[1]
    why, drop = checks.scan_frame("", "map")
    assert not drop and "no frame_id" in why
    assert checks.odom_frames("odom", "base_footprint", "map") == (None, False)
    assert checks.odom_frames("odom", "odom", "map")[1] and checks.odom_frames("odom", "map", "map")[1]
    why, drop = checks.odom_frames("map", "base_link", "map")
    assert not drop and "map frame" in why
    assert checks.map_frame_of("map", "map") is None and checks.map_frame_of("", "map") is None
    assert "map_frame to 'odom'" in (checks.map_frame_of("odom", "map") or "")


def test_the_node_stops_on_a_scan_in_a_world_frame_and_drives_again_on_a_good_one() -> None:
    node, tr = _node()
    for i in range(5):
        tr.t = 0.1 * i
        node.on_odom(_odom(100.0 + tr.t))
        node.on_scan(_scan(100.0 + tr.t))
    assert tr.cmds[-1].v > 0.0 or tr.cmds[-1].w != 0.0
    tr.t = 0.5
    node.on_odom(_odom(100.5))
    with pytest.raises(Exception, match="world-fixed frame 'odom'"):
        node.on_scan(_scan(100.5, frame="odom"))
    assert tr.cmds[-1] == Twist(0.0, 0.0) and node.core.mode.startswith("stopped: bad scan")
    tr.t = 0.6
    node.on_odom(_odom(100.6))
    node.on_scan(_scan(100.6))
    assert tr.cmds[-1] != Twist(0.0, 0.0)
    # odometry of a world frame is dropped (the robot stops when the good one is stale); a map in another frame too
    with pytest.raises(Exception, match="child_frame_id"):
        node.on_odom(_odom(100.7, child="odom"))
    with pytest.raises(Exception, match="not the node's map_frame"):
        node.on_map(SimpleNamespace(header=SimpleNamespace(frame_id="odom")))
    tr.t = 1.3  # the last good odometry is 0.7 s old
    node.on_scan(_scan(101.3))
    assert tr.cmds[-1] == Twist(0.0, 0.0) and node.core.mode == "watchdog: pose stale"


def test_dropped_stale_inputs_are_in_the_stats_and_said() -> None:
    node, tr = _node(stats_period_s=0.01)
    node.last_stats = -1e9
    tr.drops = {"/scan": 3}
    tr.t = 100.1
    node.on_odom(_odom(100.07))
    node.on_scan(_scan(100.07))  # 30 ms old when it arrives
    assert tr.stats_out[-1]["dropped"] == {"/scan": 3}
    assert tr.stats_out[-1]["scan_age_max_ms"] == pytest.approx(30.0, abs=1e-3)
    assert any("dropped stale messages (3 on /scan)" in w for w in tr.warnings), tr.warnings
    n = len(tr.warnings)
    node.last_stats = -1e9
    tr.t = 100.2
    node.on_odom(_odom(100.2))
    node.on_scan(_scan(100.2))
    assert len(tr.warnings) == n  # nothing new dropped: nothing said
