"""What the ROS 2 tests share: the nodes as separate processes, and the Fast DDS peers built from their IDL."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys
import time
from typing import Any

import pytest

PEERS = pathlib.Path(__file__).resolve().parents[1] / "peers" / "fastdds"


def spawn(env: dict[str, str], log: pathlib.Path, *args: str) -> subprocess.Popen[bytes]:
    """``hybridnav ARGS`` in its own process, its output to ``log``."""
    f = open(log, "wb")  # noqa: SIM115 - closed with the process
    return subprocess.Popen([sys.executable, "-m", "hybridnav.cli", *args], env=env, stdout=f, stderr=subprocess.STDOUT)


def wait_up(nav_log: pathlib.Path, status: list[Any] | None = None, timeout_s: float = 90.0) -> None:
    """Until the navigator says it is up (its log) and, given ``status`` (what a probe heard on the simulator's
    status topic), the simulator publishes: on a loaded machine either may take several seconds to start."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        up = nav_log.exists() and "navigator up on ROS 2" in nav_log.read_text(errors="replace")
        if up and (status is None or status):
            time.sleep(0.5)  # the latched map and goal reach the navigator
            return
        time.sleep(0.1)
    raise AssertionError(f"the navigator or the simulator did not come up within {timeout_s} s")


def stop(*procs: subprocess.Popen[bytes]) -> None:
    """SIGINT each, as Ctrl-C would; killed after 20 s."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(2)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()


def build_fastdds_peer(factory: pytest.TempPathFactory, idl: str, cpp: str) -> pathlib.Path:
    """A C++ Fast DDS program of tests/peers/fastdds: its IDL through fastddsgen, compiled with g++. Skips where
    Fast DDS is not installed (fails instead with HYBRIDNAV_REQUIRE_FASTDDS=1, as CI sets it)."""
    tools = [shutil.which("fastddsgen"), shutil.which("g++")]
    have_lib = any(pathlib.Path(d).glob("libfastrtps.so*") for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib"))
    if not all(tools) or not have_lib:
        if os.environ.get("HYBRIDNAV_REQUIRE_FASTDDS") == "1":
            raise AssertionError("Fast DDS is required here: make ros-deps installs libfastrtps-dev fastddsgen g++")
        pytest.skip("Fast DDS (libfastrtps-dev, fastddsgen) is not installed: make ros-deps")
    out = factory.mktemp("fastdds_" + pathlib.Path(cpp).stem)
    # -t: its preprocessed IDL goes beside the output, not to Java's temporary folder (/tmp, whatever TMPDIR says)
    gen = ["fastddsgen", "-replace", "-t", str(out), "-d", str(out), str(PEERS / idl)]
    subprocess.run(gen, check=True, capture_output=True)
    stem = pathlib.Path(idl).stem
    sources = [str(PEERS / cpp), str(out / f"{stem}.cxx"), str(out / f"{stem}PubSubTypes.cxx")]
    exe = out / pathlib.Path(cpp).stem
    cmd = ["g++", "-std=c++17", "-O1", "-o", str(exe), *sources, f"-I{out}", "-lfastrtps", "-lfastcdr"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    return exe
