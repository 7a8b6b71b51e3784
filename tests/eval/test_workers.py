"""A worker process that dies mid-run (killed for memory, say) never hangs an evaluation."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time

import pytest

from hybridnav.eval.runner import EpisodeRecord, evaluate
from hybridnav.eval.spec import RunSpec

N = 40


def test_a_killed_worker_reruns_its_episodes_instead_of_hanging(caplog: pytest.LogCaptureFixture) -> None:
    out: dict[str, object] = {}

    def run() -> None:
        try:
            out["result"] = evaluate(
                RunSpec.create("navigation", "map2", N, 0, workers=2, pose="ground_truth"), progress=False
            )
        except Exception as e:  # surfaced to the assertion below
            out["error"] = e

    t = threading.Thread(target=run, daemon=True)
    t.start()
    deadline = time.monotonic() + 120
    killed = False
    while time.monotonic() < deadline and t.is_alive():
        kids = [p for p in mp.active_children() if p.pid is not None and p.is_alive()]
        if len(kids) >= 2:
            time.sleep(1.5)  # the workers have started episodes
            try:
                os.kill(kids[0].pid, signal.SIGKILL)  # type: ignore[arg-type]
                killed = True
                break
            except ProcessLookupError:
                continue
        time.sleep(0.05)
    t.join(timeout=240)
    assert not t.is_alive(), "the evaluation hung after a worker was killed"
    assert killed, "no worker process seen"
    assert "error" not in out, out.get("error")
    assert "a worker process died; running the" in caplog.text  # the kill landed mid-run and was recovered
    records: list[EpisodeRecord] = out["result"][1]  # type: ignore[index]
    assert sorted(r.index for r in records) == list(range(N))
    # the same episodes as a serial run: a rerun episode is seeded as before
    _, serial = evaluate(RunSpec.create("navigation", "map2", N, 0, workers=1, pose="ground_truth"), progress=False)
    assert [(r.success, r.steps) for r in sorted(records, key=lambda r: r.index)] == [
        (r.success, r.steps) for r in serial
    ]
