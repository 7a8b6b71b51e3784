"""``hybridnav bench slam-replay``: the live SLAM node (``ros2 slam`` or ``ros slam``, a process of its own) fed a
recorded drive at its recorded rate over ROS 2 (DDS) or ROS 1 (a roscore of its own), measured: every scan sent
against every scan the node took, the map publication time (render + publish) through the run, and the node's memory
against its keyframes and scans.

The drive is a CARMEN log or a ROS 1 / ROS 2 bag (:func:`~hybridnav.slam.logs.read_drive`): this process (a
:class:`Player`: :class:`hybridnav.ros2.replay.Ros2Player`, :class:`hybridnav.ros1.replay.Ros1Player`) publishes each
scan's odometry on ``/odom`` and then the scan on ``/scan`` (sensor_msgs/LaserScan; best effort on ROS 2) at the scan's
recorded instant over ``rate`` (stamps are the recording's: the node maps on them), and every ``sample_every_s`` samples
the node's memory (``/proc``) with its figures (``~/stats``). Outputs in ``out``: ``replay.json``, ``replay.md``,
``replay.png`` and the node's map; a one-line summary.
"""

from __future__ import annotations

import json
import pathlib
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from hybridnav.node.soak import proc_sample


@dataclass(frozen=True)
class ReplaySpec:
    log: str
    rate: float = 1.0
    #: replay at most this long (s of the recording; 0: all of it)
    seconds: float = 0.0
    sample_every_s: float = 10.0
    map_update_interval: float = 5.0
    out: str = "runs/slam-replay"
    #: the ROS version (the player's)
    ros: int = 2


class StatsHeard:
    """The SLAM node's newest figures as a player hears them on its ``~stats`` (JSON), under ``lock``."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.stats: dict[str, Any] = {}

    def _on_stats(self, m: Any) -> None:
        with self.lock:
            self.stats = json.loads(m.data)


class Player(Protocol):
    """One ROS version's side of a replay: publishes a drive's scans and odometry, hears the SLAM node's figures."""

    lock: threading.Lock
    #: the SLAM node's newest figures (its ``~stats``)
    stats: dict[str, Any]
    #: what the SLAM node's log says once it is up
    up_marker: str

    def send(
        self, t: float, ranges: np.ndarray, angles: np.ndarray, odom: np.ndarray, rmax: float, rmin: float
    ) -> None:
        """The odometry (x, y, yaw in the odom frame; m, rad), then the scan (m; beam angles in rad), stamped ``t``
        (s of the recording)."""

    def command(self, params: dict[str, str], flags: list[str]) -> list[str]:
        """The SLAM node's ``hybridnav`` command line with node parameters and flags."""

    def close(self) -> None: ...


def run_replay(
    spec: ReplaySpec, make_player: Callable[[pathlib.Path], Player], progress: Any = print
) -> dict[str, Any]:
    """Replay ``spec.log`` into a live SLAM node over the player ``make_player(out)`` gives (see the module
    docstring); the record, also written to ``spec.out``."""
    from hybridnav.io import atomic_write_text
    from hybridnav.node.managed import Managed, SoakError
    from hybridnav.slam.logs import read_drive

    out = pathlib.Path(spec.out)
    out.mkdir(parents=True, exist_ok=True)
    drive = read_drive(spec.log)
    n = len(drive)
    if spec.seconds > 0:
        n = int(np.searchsorted(drive.times, drive.times[0] + spec.seconds))
    player = make_player(out)
    params = {"stats_period_s": "1.0", "map_update_interval": f"{spec.map_update_interval}"}
    slam = Managed("slam", player.command(params, ["--out", str(out / "map")]), out / "slam.log")
    slam.start()
    samples: list[dict[str, Any]] = []
    try:
        deadline = time.monotonic() + 180.0
        while player.up_marker not in (out / "slam.log").read_text(errors="replace"):
            if slam.dead() or time.monotonic() > deadline:
                raise SoakError(f"the SLAM node did not come up (its log: {out / 'slam.log'})")
            time.sleep(0.2)
        time.sleep(1.0)  # discovery: the node's readers match this process's writers (ROS 1: connect)
        t0_wall, t0 = time.monotonic(), float(drive.times[0])
        next_sample = t0_wall
        for i in range(n):
            due = t0_wall + (float(drive.times[i]) - t0) / spec.rate
            while (now := time.monotonic()) < due:
                time.sleep(min(due - now, 0.05))
            player.send(drive.times[i], drive.ranges[i], drive.angles, drive.odom[i], drive.range_max, drive.range_min)
            if now >= next_sample:
                next_sample = now + spec.sample_every_s
                samples.append(_sample(player, slam, i + 1, now - t0_wall))
                if len(samples) % 6 == 1:
                    progress(sample_line(samples[-1], n))
            if slam.dead():
                raise SoakError(f"the SLAM node died (its log: {out / 'slam.log'})")
        time.sleep(max(3.0, 2 * spec.map_update_interval))  # the last scans matched, a last map out
        samples.append(_sample(player, slam, n, time.monotonic() - t0_wall))
    finally:
        slam.stop()
        player.close()
    final = _final_summary((out / "slam.log").read_text(errors="replace"))
    # the log by its name: a record that travels (into a repository) carries no path of this machine
    setup = {**asdict(spec), "log": pathlib.Path(spec.log).name, "out": pathlib.Path(spec.out).name}
    record = {"setup": {**setup, "scans": n, "source": pathlib.Path(drive.source).name,
                        "recording_s": float(drive.times[n - 1] - drive.times[0])},
              "samples": samples, "final": final, "summary": summarize(samples, n, final)}  # fmt: skip
    atomic_write_text(out / "replay.json", json.dumps(record, indent=1))
    atomic_write_text(out / "replay.md", replay_markdown(record))
    plot_replay(record, str(out / "replay.png"))
    return record


def _sample(player: Player, slam: Any, sent: int, t: float) -> dict[str, Any]:
    with player.lock:
        stats = dict(player.stats)
    proc = proc_sample(slam.pid) if slam.pid else None
    counts = stats.get("counts", {})
    return {"t": round(t, 1), "sent": sent, "rss_mb": None if proc is None else round(proc["rss_mb"], 1),
            "scans": counts.get("scans"), "keyframes": counts.get("keyframes"),
            "dropped_late": counts.get("dropped_late"), "render_last_ms": stats.get("render_last_ms"),
            "render_max_ms": stats.get("render_max_ms"), "match_median_ms": stats.get("match_median_ms")}  # fmt: skip


def _final_summary(log_text: str) -> dict[str, Any]:
    """The node's own summary from its log's last ``hybridnav slam: {...}`` line."""
    for line in reversed(log_text.splitlines()):
        _, sep, rest = line.partition("hybridnav slam: {")
        if sep:
            try:
                return dict(json.loads("{" + rest))
            except json.JSONDecodeError:
                return {}
    return {}


def summarize(samples: list[dict[str, Any]], sent: int, final: dict[str, Any]) -> dict[str, Any]:
    """Scans sent / taken (matched, or refused for a stamp older than the last: the recording's own disorder) /
    dropped late (the matcher was busy) / lost on the way, the map publication time's worst, and memory per
    keyframe (a least-squares line of RSS on keyframes over the samples after the first minute, with its r^2: the
    scans grow with the keyframes, so the two cannot be told apart by a fit; the node keeps 4 bytes a beam per scan
    and each keyframe's points)."""
    counts = final.get("counts", {})
    taken = counts.get("scans", 0) + counts.get("no_odometry", 0) + counts.get("out_of_order", 0)
    pts = [s for s in samples if s["t"] >= 60 and s["rss_mb"] is not None and s["keyframes"] is not None]
    fit: dict[str, float | None] = {"mb_per_keyframe": None, "fit_r2": None}
    if len(pts) >= 4:
        k = np.array([s["keyframes"] for s in pts], float)
        y = np.array([s["rss_mb"] for s in pts], float)
        slope, base = np.polyfit(k, y, 1)
        r2 = 1.0 - float(np.sum((y - (slope * k + base)) ** 2)) / max(float(np.sum((y - y.mean()) ** 2)), 1e-12)
        fit = {"mb_base": round(float(base), 1), "mb_per_keyframe": round(float(slope), 4), "fit_r2": round(r2, 3)}
    rss = [s["rss_mb"] for s in samples if s["rss_mb"] is not None]
    render = final.get("render_ms", {})
    return {
        "sent": sent, "taken": taken, "dropped_late": counts.get("dropped_late"),
        "lost": sent - taken - counts.get("dropped_late", 0), "out_of_order": counts.get("out_of_order"),
        "keyframes": counts.get("keyframes"),
        "maps": counts.get("maps"), "render_median_ms": render.get("median_ms"), "render_max_ms": render.get("max_ms"),
        "match_median_ms": final.get("match_ms", {}).get("median_ms"),
        "rss_first_mb": rss[0] if rss else None, "rss_last_mb": rss[-1] if rss else None,
        "rss_max_mb": max(rss) if rss else None, **fit,
    }  # fmt: skip


def sample_line(s: dict[str, Any], n: int) -> str:
    def f(v: Any) -> str:
        return "n/a" if v is None else f"{v:.0f}"

    return (f"  t {s['t']:7.1f} s  sent {s['sent']}/{n}  taken {s['scans']}  dropped {s['dropped_late']}  "
            f"keyframes {s['keyframes']}  RSS {f(s['rss_mb'])} MB  last map {f(s['render_last_ms'])} ms")  # fmt: skip


def summary_line(s: dict[str, Any]) -> str:
    def f(v: Any, fmt: str = ".0f") -> str:
        return "n/a" if v is None else format(v, fmt)

    return (f"slam replay: {s['sent']} scans sent, {s['taken']} taken, {s['dropped_late']} dropped late, "
            f"{s['lost']} lost; {s['keyframes']} keyframes; {s['maps']} maps, render median "
            f"{f(s['render_median_ms'])} ms, max {f(s['render_max_ms'])} ms; RSS {f(s['rss_first_mb'])} -> "
            f"{f(s['rss_last_mb'])} MB, at most {f(s['rss_max_mb'])} MB ({f(s['mb_per_keyframe'], '.3f')} MB per "
            f"keyframe, r^2 {f(s['fit_r2'], '.2f')})")  # fmt: skip


def replay_markdown(record: dict[str, Any]) -> str:
    rows = ["| t (s) | scans sent | taken | dropped late | keyframes | RSS (MB) | last map render (ms) |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    for s in record["samples"][::6] + record["samples"][-1:]:
        render = "n/a" if s["render_last_ms"] is None else f"{s['render_last_ms']:.0f}"
        rows.append(f"| {s['t']:.0f} | {s['sent']} | {s['scans']} | {s['dropped_late']} | {s['keyframes']} | "
                    f"{s['rss_mb']} | {render} |")  # fmt: skip
    st = record["setup"]
    return (
        f"# SLAM replay: {st['source']} at {st['rate']}x ({st['recording_s']:.0f} s of recording)\n\n"
        f"{summary_line(record['summary'])}\n\n" + "\n".join(rows) + "\n"
    )


def plot_replay(record: dict[str, Any], path: str) -> None:
    """replay.png: the node's memory against time and keyframes, and each map's render time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.eval.plots import save_figure

    ss = [s for s in record["samples"] if s["rss_mb"] is not None]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8))
    axes[0].plot([s["t"] / 60 for s in ss], [s["rss_mb"] for s in ss], "o-", ms=2)
    axes[0].set_xlabel("minutes")
    axes[0].set_ylabel("SLAM node RSS (MB)")
    kf = [(s["keyframes"], s["rss_mb"]) for s in ss if s["keyframes"] is not None]
    if kf:
        axes[1].plot(*zip(*kf, strict=True), "o", ms=2)
    axes[1].set_xlabel("keyframes")
    axes[1].set_ylabel("RSS (MB)")
    rl = [(s["t"] / 60, s["render_last_ms"]) for s in record["samples"] if s["render_last_ms"] is not None]
    if rl:
        axes[2].plot(*zip(*rl, strict=True), "o-", ms=2)
    axes[2].axhline(500, color="tab:red", lw=0.8, label="0.5 s")
    axes[2].set_xlabel("minutes")
    axes[2].set_ylabel("map render (ms)")
    axes[2].legend(fontsize=8)
    fig.suptitle(summary_line(record["summary"])[:120], fontsize=8)
    save_figure(fig, path)
