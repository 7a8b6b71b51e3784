"""``hybridnav bench sim``: simulator throughput (robot-steps per second) and memory.

One step = one control period of one robot with its LiDAR read (and its camera frame rendered when
``frames``), with uniformly random actions, so collisions and resets are part of what is timed.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hybridnav.envs.nav import NavEnv, NavVectorEnv


@dataclass(frozen=True)
class BenchRecord:
    case: str  # "single" or "vector"
    map: str
    n_envs: int
    beams: int
    frames: bool
    steps_per_s: float  # robot-steps per second, all envs together
    steps: int
    seconds: float
    robot: str = "turtlebot3_burger"


def _time_single(map_name: str, beams: int | None, frames: bool, min_s: float, seed: int) -> BenchRecord:
    kw: dict[str, Any] = {"map": map_name, "frames": frames}
    if beams is not None:
        kw["lidar"] = {"beams": beams}
    env = NavEnv(**kw)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    acts = rng.uniform(-1, 1, size=(4096, 2)).astype(np.float32)
    for i in range(50):  # warm-up (compilation is cached, first calls are not)
        _, _, te, tr, _ = env.step(acts[i])
        if te or tr:
            env.reset()
    n = 0
    t0 = time.perf_counter()
    while True:
        for _ in range(200):
            _, _, te, tr, _ = env.step(acts[n % 4096])
            n += 1
            if te or tr:
                env.reset()
        el = time.perf_counter() - t0
        if el >= min_s:
            break
    return BenchRecord("single", map_name, 1, env.config.lidar.beams, frames, n / el, n, el)


def _time_vector(
    map_name: str, n_envs: int, beams: int, frames: bool, min_s: float, seed: int, robot: str | None = None
) -> BenchRecord:
    from dataclasses import replace

    from hybridnav.envs.config import robot_env_config
    from hybridnav.robot import DEFAULT_PROFILE

    env = NavVectorEnv(n_envs, replace(robot_env_config(map_name, robot, beams), frames=frames))
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    acts = rng.uniform(-1, 1, size=(64, n_envs, 2)).astype(np.float32)
    for i in range(5):
        env.step(acts[i])
    n = 0
    t0 = time.perf_counter()
    while True:
        for _ in range(10):
            env.step(acts[n % 64])
            n += 1
        el = time.perf_counter() - t0
        if el >= min_s:
            break
    return BenchRecord(
        "vector", map_name, n_envs, beams, frames, n * n_envs / el, n * n_envs, el, robot or DEFAULT_PROFILE
    )


def memory_probe(n_envs: int, map_name: str, beams: int, steps: int) -> dict[str, Any]:
    """Peak resident memory (MB) of a fresh process that builds a vector env of ``n_envs`` and steps it."""
    code = (
        "import resource, numpy as np\n"
        "from hybridnav.envs.nav import NavVectorEnv\n"
        "base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        f"env = NavVectorEnv({n_envs}, map={map_name!r}, lidar={{'beams': {beams}}})\n"
        "env.reset(seed=0)\n"
        "rng = np.random.default_rng(0)\n"
        f"for _ in range({steps}): env.step(rng.uniform(-1, 1, size=({n_envs}, 2)))\n"
        "peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "arrays = sum(v.nbytes for v in vars(env.sim).values() if isinstance(v, np.ndarray))\n"
        "print(base / 1024, peak / 1024, arrays / 2**20)\n"
    )
    outp = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    base, peak, arrays = float(outp[-3]), float(outp[-2]), float(outp[-1])
    return {
        "case": "memory",
        "map": map_name,
        "n_envs": n_envs,
        "beams": beams,
        "peak_rss_mb": peak,
        "rss_after_imports_mb": base,
        "env_arrays_mb": arrays,
    }


def run_sim_bench(quick: bool = False, seed: int = 0, progress: Any = None) -> list[dict[str, Any]]:
    """All cases of the simulator benchmark, as a list of JSON-ready records."""
    min_s = 0.3 if quick else 1.5
    records: list[dict[str, Any]] = []

    def add(rec: BenchRecord) -> None:
        records.append(asdict(rec))
        if progress:
            progress(rec)

    for beams in (24, 360):
        for frames in (False, True):
            add(_time_single("map2", beams, frames, min_s, seed))
    add(_time_single("irsim_world", None, False, min_s, seed))
    for n in (1, 16, 256):
        for beams in (24, 360):
            for frames in (False, True):
                add(_time_vector("map2", n, beams, frames, min_s if n < 256 or not frames else min_s / 2, seed))
    # a polygon footprint against the circle: the Limo's exact rectangle-vs-world collision checks, same run
    for m in ("map2", "map3", "turtlebot3_world"):
        for robot in ("turtlebot3_burger", "limo"):
            add(_time_vector(m, 256, 24, False, min_s, seed, robot))
    records.append(memory_probe(1024, "map2", 24, 20))
    if progress:
        progress(records[-1])
    return records
