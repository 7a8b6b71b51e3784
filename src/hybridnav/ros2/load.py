"""``hybridnav bench load``: the navigator under a heavy robot's sensors on ROS 2, measured from outside.

The simulator (``ros2 sim`` with ``--scan-hz``, ``--beams``, ``--camera-hz``, ``--camera-size``: by default a 40 Hz,
1,440-beam LiDAR and a 30 Hz 640 x 480 camera, the simulation stepping once per scan) and the navigator (``ros2
navigate``: builtin AMCL, a command on every scan it handles, its figures on ``~/stats`` every second) run as
processes of their own, both on the wall clock (the stamps are wall time, so a scan's age on arrival is real).
This process sends random reachable goals on ``/goal_pose`` (a new one when the last is reached, or after
``goal_every_s``) and relays the scans to the navigator (``/scan`` -> :data:`RELAY`, one more DDS hop), which lets
it play the network's faults: every ``burst_every_s`` it holds the scans back for ``burst_hold_s`` and then sends
them all at once (a network hiccup: in order, each newer than the last), which the navigator must drop as stale
rather than queue; through the middle third of the run it passes every other scan only (the rate halves), which
the navigator must say, and say again when the rate comes back.

Per window of ``window_s``: the topics' rates (scans, frames, commands), the navigator's scan -> command latency
(median, p99, max), the scans' age on arrival (node clock minus stamp: transport and any queue), the stale messages
it dropped and its CPU share. Outputs: ``load.json``, ``load.md`` (the windows as a table), ``load.png`` and a
one-line summary.
"""

from __future__ import annotations

import json
import pathlib
import threading
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hybridnav.node.soak import GoalSampler, proc_sample

#: the topic the scans are relayed on, for the navigator
RELAY = "/load/scan"


@dataclass(frozen=True)
class LoadSpec:
    """A load run's settings (s of wall clock unless said)."""

    seconds: float = 60.0
    map: str = "map2"
    seed: int = 0
    scan_hz: float = 40.0
    beams: int = 1440
    camera_hz: float = 30.0
    camera_size: tuple[int, int] = (640, 480)
    method: str = "hybrid"
    window_s: float = 10.0
    burst_every_s: float = 10.0
    burst_hold_s: float = 0.5
    #: pass every other scan through the middle third of the run
    halve: bool = True
    goal_every_s: float = 40.0
    out: str = "runs/load"


class Observer:
    """What this process hears (counts per window, the navigator's stats) and what it sends (goals, bursts)."""

    def __init__(self, spec: LoadSpec) -> None:
        from hybridnav.ros2 import msgs as M
        from hybridnav.ros2.transport import LATCHED, SENSOR, Ros2Node
        from hybridnav.world.registry import load_map

        self.M, self.spec = M, spec
        self.node = Ros2Node("hybridnav_load")
        self.lock = threading.Lock()
        self.counts = {"scan": 0, "image": 0, "cmd_vel": 0}
        self.stats: list[dict[str, Any]] = []
        self.truth: tuple[float, float, float] | None = None
        self.mode = ""
        self.relay = self.node.publisher(RELAY, M.LaserScan, SENSOR)
        #: what the relay does: "pass", "hold" (keep them for a burst) or "halve" (every other one)
        self.relay_mode = "pass"
        self.held: list[Any] = []
        self._odd = False
        self.target: tuple[float, ...] = (1e9, 1e9)
        self.sampler = GoalSampler(load_map(spec.map))
        self.node.subscribe("/scan", M.LaserScan, self._on_scan, SENSOR)
        self.node.subscribe("/camera/image_raw", M.Image, lambda m: self._count("image"), SENSOR)
        self.node.subscribe("/cmd_vel", M.Twist, lambda m: self._count("cmd_vel"))
        self.node.subscribe("/hybridnav_navigator/stats", M.String, self._on_stats)
        self.node.subscribe("/hybridnav_navigator/mode", M.String, self._on_mode, LATCHED)
        self.node.subscribe("/hybridnav_sim/status", M.String, self._on_status, LATCHED)
        self.goal_pub = self.node.publisher("/goal_pose", M.PoseStamped)

    def _count(self, what: str) -> None:
        with self.lock:
            self.counts[what] += 1

    def _on_scan(self, m: Any) -> None:
        with self.lock:
            self.counts["scan"] += 1
            mode = self.relay_mode
            if mode == "hold":
                self.held.append(m)
                return
            self._odd = not self._odd
            if mode == "halve" and self._odd:
                return
        self.relay(m)

    def release(self) -> int:
        """Send the held scans back to back; how many."""
        with self.lock:
            held, self.held, self.relay_mode = self.held, [], "pass"
        for m in held:
            self.relay(m)
        return len(held)

    def _on_stats(self, m: Any) -> None:
        s = json.loads(m.data)
        with self.lock:
            self.stats.append({**s, "t_wall": time.monotonic()})

    def _on_mode(self, m: Any) -> None:
        with self.lock:
            self.mode = str(m.data)

    def _on_status(self, m: Any) -> None:
        status = json.loads(m.data)
        pose = status.get("pose")
        with self.lock:
            self.truth = None if pose is None else (float(pose[0]), float(pose[1]), float(pose[2]))
            self.target = tuple(status.get("goal", (1e9, 1e9)))

    def take(self) -> tuple[dict[str, int], list[dict[str, Any]]]:
        """The counts and the stats since the last take."""
        with self.lock:
            counts, stats = dict(self.counts), self.stats
            self.counts = dict.fromkeys(self.counts, 0)
            self.stats = []
        return counts, stats

    def send_goal(self, rng: np.random.Generator) -> tuple[float, float] | None:
        with self.lock:
            truth, target = self.truth, self.target
        # not onto the target object (the hybrid's policy would take over near it)
        goal = None if truth is None else self.sampler.sample(rng, truth[:2], [(target[0], target[1], 0.6)])
        if goal is not None:
            M = self.M
            self.goal_pub(M.PoseStamped(header=M.Header(frame_id="map"),
                                        pose=M.Pose(position=M.Point(x=goal[0], y=goal[1]))))  # fmt: skip
        return goal


def window_figures(counts: dict[str, int], stats: list[dict[str, Any]], dt: float) -> dict[str, Any]:
    """One window's figures from the counts heard and the navigator's stats reports in it."""
    lat = sorted(v for s in stats for v in s.get("latency_ms", []))

    def q(v: list[float], f: float) -> float | None:
        return v[min(len(v) - 1, int(f * len(v)))] if v else None

    ages = [s["scan_age_max_ms"] for s in stats if "scan_age_max_ms" in s]
    medians = sorted(s["scan_age_median_ms"] for s in stats if "scan_age_median_ms" in s)
    dropped = stats[-1].get("dropped", {}) if stats else {}
    return {
        "rates_hz": {k: round(v / dt, 2) for k, v in counts.items()},
        "latency_ms": {"median": q(lat, 0.5), "p99": q(lat, 0.99), "max": lat[-1] if lat else None, "n": len(lat)},
        "scan_age_ms": {"median": q(medians, 0.5), "max": max(ages) if ages else None},
        "dropped_total": dict(dropped),
        "step_median_ms": q(sorted(s.get("step_median_ms", 0.0) for s in stats), 0.5),
    }


def run_load(spec: LoadSpec, progress: Any = print) -> dict[str, Any]:
    """Run the load test (see the module docstring); its record, also written to ``spec.out``."""
    from hybridnav.io import atomic_write_text
    from hybridnav.node.managed import Managed

    out = pathlib.Path(spec.out)
    out.mkdir(parents=True, exist_ok=True)
    w, h = spec.camera_size
    sim = Managed("sim", ["ros2", "sim", "--map", spec.map, "--seed", str(spec.seed), "--continuous", "--no-goal",
                          "--wall-clock", "--beams", str(spec.beams), "--scan-hz", str(spec.scan_hz), "--camera-hz",
                          str(spec.camera_hz), "--camera-size", f"{w}x{h}"], out / "sim.log")  # fmt: skip
    obs = Observer(spec)
    sim.start()
    nav: Any = None
    try:
        truth = _wait(lambda: obs.truth, 120.0, "the simulator did not publish its status", sim)
        params = {"scan_topic": RELAY, "localization": "builtin", "publish_on_scan": "true", "stats_period_s": "1.0",
                  "method": spec.method, "initial_x": f"{truth[0]:.4f}", "initial_y": f"{truth[1]:.4f}",
                  "initial_yaw": f"{truth[2]:.4f}"}  # fmt: skip
        nav = Managed("navigator", ["ros2", "navigate", *[a for k, v in params.items() for a in ("-p", f"{k}:={v}")]],
                      out / "navigator.log")  # fmt: skip
        nav.start()
        _wait(lambda: obs.stats or None, 180.0, "the navigator published no stats", nav)
        windows, events = drive(obs, spec, {"sim": sim, "navigator": nav}, progress)
    finally:
        if nav is not None:
            nav.stop()
        sim.stop()
        obs.node.close()
    said = said_in((out / "navigator.log").read_text(errors="replace"))
    record = {"setup": {**asdict(spec), "camera_size": list(spec.camera_size)}, "windows": windows,
              "events": events, "summary": {**summarize(windows, events), "said": said}}  # fmt: skip
    atomic_write_text(out / "load.json", json.dumps(record, indent=1))
    atomic_write_text(out / "load.md", load_markdown(record))
    plot_load(record, str(out / "load.png"))
    return record


def drive(obs: Observer, spec: LoadSpec, procs: dict[str, Any], progress: Any) -> tuple[list[Any], dict[str, int]]:
    """The measured part: goals, the relay's bursts and halved third, a record per window; (windows, events)."""
    rng = np.random.default_rng(spec.seed)
    windows: list[dict[str, Any]] = []
    events = {"goals": 0, "bursts": 0, "burst_scans": 0}
    obs.take()
    t0 = tw = time.monotonic()
    last_goal, last_burst, hold_until = -1e9, t0, 0.0

    def cpu() -> dict[str, float]:
        return {n: (proc_sample(p.pid) or {}).get("cpu_s", 0.0) for n, p in procs.items() if p.pid}

    cpu0 = cpu()
    while (now := time.monotonic()) - t0 < spec.seconds:
        done = obs.mode.startswith(("reached", "idle", "stopped")) and now - last_goal > 3.0
        if (done or now - last_goal > spec.goal_every_s) and obs.send_goal(rng) is not None:
            last_goal, events["goals"] = now, events["goals"] + 1
        third = (now - t0) / spec.seconds
        if obs.relay_mode == "hold" and now >= hold_until:
            events["burst_scans"] += obs.release()
            events["bursts"] += 1
        elif spec.burst_every_s > 0 and now - last_burst >= spec.burst_every_s and obs.relay_mode == "pass":
            obs.relay_mode, hold_until, last_burst = "hold", now + spec.burst_hold_s, now
        elif obs.relay_mode in ("pass", "halve"):
            obs.relay_mode = "halve" if spec.halve and 1 / 3 <= third < 2 / 3 else "pass"
        if now - tw >= spec.window_s:
            counts, stats = obs.take()
            rec = window_figures(counts, stats, now - tw)
            c = cpu()
            rec["cpu_share"] = {k: round((c[k] - cpu0.get(k, 0.0)) / (now - tw), 3) for k in c}
            rec["t"], rec["relay"] = round(now - t0, 1), "halved" if 1 / 3 <= third < 2 / 3 and spec.halve else "all"
            cpu0, tw = c, now
            windows.append(rec)
            progress(window_line(rec))
        for name, p in procs.items():
            if p.dead():
                raise RuntimeError(f"the {name} died: see {p.log_path}")
        time.sleep(0.01)
    return windows, events


def said_in(log_text: str) -> dict[str, int]:
    """How often the navigator said each thing the load plays: stale messages dropped, the rate falling, rising."""
    return {
        "dropped_stale": log_text.count("dropped stale messages"),
        "rate_fell": log_text.count("LaserScan rate fell"),
        "rate_rose": log_text.count("LaserScan rate rose"),
    }


def _wait(get: Any, timeout_s: float, why: str, proc: Any) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = get()
        if v:
            return v
        if proc.dead():
            break
        time.sleep(0.1)
    from hybridnav.node.managed import SoakError

    raise SoakError(f"{why} (its log: {proc.log_path})")


def summarize(windows: list[dict[str, Any]], events: dict[str, int]) -> dict[str, Any]:
    """The whole run in a few figures: the command rate's worst window, the latency and age of the first and the
    last window (growth = last - first), the worst latency and age, the stale messages dropped."""

    def get(w: dict[str, Any], *keys: str) -> Any:
        for k in keys:
            w = w.get(k) if isinstance(w, dict) else None  # type: ignore[assignment]
        return w

    cmd = [get(w, "rates_hz", "cmd_vel") for w in windows]
    first, last = (windows[0], windows[-1]) if windows else ({}, {})
    lat_max = [v for v in (get(w, "latency_ms", "max") for w in windows) if v is not None]
    age_max = [v for v in (get(w, "scan_age_ms", "max") for w in windows) if v is not None]
    return {
        "windows": len(windows), **events,
        "scan_hz": [get(w, "rates_hz", "scan") for w in windows], "image_hz": [get(w, "rates_hz", "image")
                                                                              for w in windows],
        "cmd_hz_min": min(cmd) if cmd else None,
        "latency_median_first_ms": get(first, "latency_ms", "median"),
        "latency_median_last_ms": get(last, "latency_ms", "median"),
        "latency_p99_worst_ms": max((v for v in (get(w, "latency_ms", "p99") for w in windows) if v is not None),
                                    default=None),
        "latency_max_ms": max(lat_max) if lat_max else None,
        "scan_age_median_first_ms": get(first, "scan_age_ms", "median"),
        "scan_age_median_last_ms": get(last, "scan_age_ms", "median"),
        "scan_age_max_ms": max(age_max) if age_max else None,
        "dropped": get(last, "dropped_total") or {},
        "navigator_cpu_share": [get(w, "cpu_share", "navigator") for w in windows],
    }  # fmt: skip


def window_line(r: dict[str, Any]) -> str:
    lat, age, rates = r["latency_ms"], r["scan_age_ms"], r["rates_hz"]

    def f(v: Any) -> str:
        return "n/a" if v is None else f"{v:.1f}"

    return (f"  t {r['t']:6.1f} s  scans {rates['scan']:5.1f} Hz  frames {rates['image']:5.1f} Hz  commands "
            f"{rates['cmd_vel']:5.1f} Hz  latency median {f(lat['median'])} p99 {f(lat['p99'])} max {f(lat['max'])} ms"
            f"  scan age median {f(age['median'])} max {f(age['max'])} ms  dropped {r['dropped_total']}  navigator "
            f"CPU {100 * r['cpu_share'].get('navigator', 0.0):.0f} %")  # fmt: skip


def summary_line(s: dict[str, Any]) -> str:
    def f(key: str) -> str:
        v = s.get(key)
        return "n/a" if v is None else f"{v:.1f}"

    return (
        f"load: commands >= {f('cmd_hz_min')} Hz in every window; latency median {f('latency_median_first_ms')} -> "
        f"{f('latency_median_last_ms')} ms (first -> last window), p99 <= {f('latency_p99_worst_ms')}, max "
        f"{f('latency_max_ms')} ms; scan age median {f('scan_age_median_first_ms')} -> "
        f"{f('scan_age_median_last_ms')} ms, max {f('scan_age_max_ms')} ms; dropped {s['dropped']} "
        f"({s['bursts']} bursts)"
    )


def load_markdown(record: dict[str, Any]) -> str:
    s = record["setup"]
    rows = ["| t (s) | scans (Hz) | frames (Hz) | commands (Hz) | latency median / p99 / max (ms) | scan age median / "
            "max (ms) | dropped so far | navigator CPU |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip

    def f(v: Any) -> str:
        return "n/a" if v is None else f"{v:.1f}"

    for r in record["windows"]:
        lat, age, rates = r["latency_ms"], r["scan_age_ms"], r["rates_hz"]
        rows.append(f"| {r['t']:.0f} | {rates['scan']:.1f} | {rates['image']:.1f} | {rates['cmd_vel']:.1f} | "
                    f"{f(lat['median'])} / {f(lat['p99'])} / {f(lat['max'])} | {f(age['median'])} / {f(age['max'])} | "
                    f"{r['dropped_total']} | {100 * r['cpu_share'].get('navigator', 0.0):.0f} % |")  # fmt: skip
    head = (f"# Load: {s['scan_hz']:.0f} Hz x {s['beams']} beams, {s['camera_hz']:.0f} Hz "
            f"{s['camera_size'][0]} x {s['camera_size'][1]} camera, {s['method']} on {s['map']}\n\n"
            f"{summary_line(record['summary'])}\n\n")  # fmt: skip
    return head + "\n".join(rows) + "\n"


def plot_load(record: dict[str, Any], path: str) -> None:
    """load.png: the rates, the latency and the scans' age per window."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.eval.plots import save_figure

    ws = record["windows"]
    t = [w["t"] for w in ws]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for k in ("scan", "image", "cmd_vel"):
        axes[0].plot(t, [w["rates_hz"][k] for w in ws], "o-", label=k)
    axes[0].set_ylabel("rate (Hz)")
    axes[0].legend(fontsize=8)
    for k in ("median", "p99", "max"):
        axes[1].plot(t, [w["latency_ms"][k] for w in ws], "o-", label=k)
    axes[1].set_ylabel("scan -> cmd (ms)")
    axes[1].legend(fontsize=8)
    for k in ("median", "max"):
        axes[2].plot(t, [w["scan_age_ms"][k] for w in ws], "o-", label=k)
    axes[2].set_ylabel("scan age (ms)")
    axes[2].set_xlabel("s")
    axes[2].legend(fontsize=8)
    fig.suptitle(summary_line(record["summary"])[:120], fontsize=8)
    save_figure(fig, path)
