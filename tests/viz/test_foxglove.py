"""The live Foxglove view: a client speaking the Foxglove WebSocket protocol receives the scans of a running
episode; the same channels read back from an MCAP file; the layout shows what the view publishes."""

from __future__ import annotations

import asyncio
import json
import pathlib
import struct
import threading
import time
from typing import Any

import numpy as np

from extras_skip import needs_extra
from hybridnav.cli import main


def _client(port: int, topics: list[str], got: dict[str, Any], ready: threading.Event, stop: threading.Event) -> None:
    import websockets

    async def run() -> None:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
            ids: dict[str, int] = {}
            while not all(t in ids for t in topics):
                m = await asyncio.wait_for(ws.recv(), 10)
                if isinstance(m, str) and json.loads(m)["op"] == "advertise":
                    ids.update({c["topic"]: c["id"] for c in json.loads(m)["channels"]})
            subs = [{"id": k + 1, "channelId": ids[t]} for k, t in enumerate(topics)]
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            await asyncio.sleep(0.3)
            ready.set()
            while not stop.is_set():
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.5)
                except TimeoutError:
                    continue
                if isinstance(m, bytes) and m[0] == 1:  # message data: opcode, subscription id, log time, payload
                    sub = struct.unpack("<I", m[1:5])[0]
                    got.setdefault(topics[sub - 1], []).append(m[13:])

    asyncio.run(run())


@needs_extra("viz")
def test_a_foxglove_client_receives_the_scans_of_a_running_episode() -> None:
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec
    from hybridnav.viz.foxglove import FoxgloveView, episode_hook
    from hybridnav.world.registry import load_map

    view = FoxgloveView(load_map("map1"), port=0)
    assert view.port
    got: dict[str, Any] = {}
    ready, stop = threading.Event(), threading.Event()
    t = threading.Thread(target=_client, args=(view.port, ["/scan", "/scene", "/tf"], got, ready, stop), daemon=True)
    t.start()
    assert ready.wait(20), "the client did not subscribe"
    try:
        _, recs = evaluate(
            RunSpec.create("navigation", "map1", 1, pose="ground_truth"), progress=False, on_step=episode_hook(view)
        )
        steps = recs[0].steps
        deadline, last, still = time.monotonic() + 20, -1, 0.0
        while time.monotonic() < deadline and len(got.get("/scan", [])) < steps and still < 2.0:
            n = len(got.get("/scan", []))  # the messages in flight arrive
            still = still + 0.1 if n == last else 0.0
            last = n
            time.sleep(0.1)
    finally:
        stop.set()
        t.join(10)
        view.close()
    assert len(got.get("/scan", [])) >= 0.9 * steps, (len(got.get("/scan", [])), steps)
    assert len(got.get("/scene", [])) >= 0.9 * steps and got.get("/tf")
    # the payload is the LaserScan schema's encoding (protobuf here): it carries the 24 beams' ranges as floats
    assert max(len(p) for p in got["/scan"]) > 24 * 4


@needs_extra("viz")
def test_evaluate_writes_the_view_to_mcap(tmp_path: pathlib.Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "view.mcap"
    args = ["evaluate", "--method", "navigation", "--map", "map1", "--episodes", "1", "--pose", "ground_truth"]
    assert main([*args, "--mcap", str(path)]) == 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        schemas = {s.name for s in reader.get_summary().schemas.values()}  # type: ignore[union-attr]
    assert counts["/map"] == 1 and counts["/scan"] > 10 and counts["/scan"] == counts["/tf"] == counts["/scene"]
    assert counts["/mode"] >= 1
    assert {"foxglove.LaserScan", "foxglove.Grid", "foxglove.SceneUpdate"} <= schemas


def test_the_layout_shows_the_views_channels() -> None:
    layout = json.loads((pathlib.Path(__file__).resolve().parents[2] / "docs" / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    assert set(panels["3D!hybridnav"]["topics"]) == {"/map", "/scan", "/scene"}
    assert panels["Image!hybridnav"]["imageMode"]["imageTopic"] == "/camera"
    assert panels["RosOut!hybridnav"]["topicToRender"] == "/mode"


def test_the_arc_is_the_constant_command_rollout() -> None:
    from hybridnav.viz.foxglove import arc_points

    pts = arc_points(0.0, 0.0, 0.0, 0.2, 0.0, arc_s=1.0, n=4)
    assert np.allclose(pts[-1], [0.2, 0.0])
    circle = arc_points(0.0, 0.0, 0.0, 0.2, 0.4, arc_s=1.0, n=8)  # radius 0.5 m about (0, 0.5)
    assert np.allclose(np.hypot(circle[:, 0], circle[:, 1] - 0.5), 0.5)


@needs_extra("viz")
def test_demo_and_ros2_sim_write_the_view_too(tmp_path: pathlib.Path) -> None:
    """The demo's episodes, and the ROS 2 simulator bridge stopped after a few steps, into MCAP files."""
    import os
    import signal
    import subprocess
    import sys

    from mcap.reader import make_reader

    def topics(path: pathlib.Path) -> dict[str, int]:
        with open(path, "rb") as f:
            out: dict[str, int] = {}
            for _, ch, _ in make_reader(f).iter_messages():
                out[ch.topic] = out.get(ch.topic, 0) + 1
            return out

    demo = tmp_path / "demo.mcap"
    assert main(["demo", "--maps", "map1", "--out", str(tmp_path / "d"), "--mcap", str(demo)]) == 0
    got = topics(demo)
    assert got["/camera"] > 10 and got["/scan"] == got["/camera"] and got["/mode"] >= 2  # the hybrid switches
    sim = tmp_path / "sim.mcap"
    env = {**os.environ, "ROS_DOMAIN_ID": "211"}
    p = subprocess.Popen(
        [sys.executable, "-m", "hybridnav.cli", "ros2", "sim", "--map", "map3", "--speed", "4", "--mcap", str(sim)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
    )  # fmt: skip
    time.sleep(8)
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=30) == 0
    got = topics(sim)
    assert got["/map"] == 1 and got["/scan"] > 5 and got["/scene"] == got["/scan"]
