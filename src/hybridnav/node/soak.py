"""A soak's bookkeeping, whatever the ROS version (``hybridnav soak``): where to send the robot, what each process
costs, what each goal came to, and the summary and figures of the run.

Processes are sampled from ``/proc`` (Linux): resident memory, CPU time, threads, open file descriptors. Goals are
random free points of the map reachable from the robot (8-connected over the cells at least ``clearance_m`` from
the static map, away from the target object); each goal is recorded with its plan (``go``, ``cancel`` midway,
``preempt`` by a new goal), its result and the reason. The summary's figures are defined in :func:`summarize`.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hybridnav.geometry import flood8
from hybridnav.planning.costmap import Costmap, squared_edt
from hybridnav.world.maps import WorldMap

#: the reason of the goal under way when the soak ends (canceled then: neither a success nor a failure)
ENDED = "the soak ended"
#: the reason of a goal whose navigator a fault killed (not counted either)
FAULTED = "the navigator was killed (an injected fault)"
#: a success farther than this from its goal by the true pose (m; twice the 0.3 m success radius) is one only the
#: navigator's pose estimate believed
FALSE_SUCCESS_M = 0.6
#: goals stay this far from the target object (m): the hybrid takes a goal within its ``switch_gate_m`` (1.0 m) of
#: the target it sees for that target's approximate map position, and drives to the object; a soak's goals are
#: poses, so they keep the gate and the 0.3 m success radius away from it
TARGET_CLEAR_M = 1.3
#: a process counts as started up after this long (s): its thread and descriptor counts are compared from then
SETTLED_S = 10.0
#: the share of a soak after which memory growth is measured (of at most its first 5 minutes)
WARM_UP_S = 300.0


def proc_sample(pid: int) -> dict[str, float] | None:
    """A process's resident memory (MB), CPU time (s, user + system), threads and open file descriptors, read
    from /proc; None when it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            status = dict(line.split(":", 1) for line in f if ":" in line)
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read().rsplit(")", 1)[1].split()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    ticks = os.sysconf("SC_CLK_TCK")
    return {
        "rss_mb": int(status["VmRSS"].split()[0]) / 1024.0,
        "cpu_s": (int(stat[11]) + int(stat[12])) / ticks,  # utime, stime: fields 14 and 15 of /proc/PID/stat
        "threads": int(status["Threads"]),
        "fds": fds,
    }


class GoalSampler:
    """Random goals on ``world``'s static map: free points at least ``clearance_m`` from the walls, reachable from
    where the robot is (through cells at least ``passable_m`` from them: where its centre can go), between
    ``min_m`` and ``max_m`` away (m, map frame)."""

    def __init__(
        self, world: WorldMap, clearance_m: float = 0.3, min_m: float = 0.8, max_m: float = 4.0,
        passable_m: float = 0.12,
    ) -> None:  # fmt: skip
        self.costmap = Costmap.from_world(world)
        cm = self.costmap
        clearance = np.sqrt(squared_edt(cm.static_lethal)) * cm.resolution
        self.passable = (clearance >= passable_m) & ~cm.unknown
        self.free = (clearance >= clearance_m) & ~cm.unknown
        self.min_m, self.max_m = min_m, max_m

    def sample(
        self, rng: np.random.Generator, robot_xy: tuple[float, float], avoid: list[tuple[float, float, float]]
    ) -> tuple[float, float] | None:
        """A goal (x, y) reachable from ``robot_xy``, outside each (x, y, radius) of ``avoid`` (the target object,
        the robot itself); None when the map has none."""
        cm = self.costmap
        j, i = cm.world_to_cell(*robot_xy)
        h, w = self.free.shape
        if not (0 <= j < h and 0 <= i < w):
            return None
        passable = self.passable.copy()
        passable[j, i] = True  # the robot's own cell, however near a wall it stands
        reach = flood8(passable, j, i) & self.free
        js, is_ = np.nonzero(reach)
        if not len(js):
            return None
        xs = cm.origin[0] + (is_ + 0.5) * cm.resolution
        ys = cm.origin[1] + (js + 0.5) * cm.resolution
        d = np.hypot(xs - robot_xy[0], ys - robot_xy[1])
        ok = (d >= self.min_m) & (d <= self.max_m)
        for ax, ay, ar in avoid:
            ok &= np.hypot(xs - ax, ys - ay) > ar
        if not ok.any():
            ok = d >= 0.5 * self.min_m  # a small map: any reachable point not under the robot
            if not ok.any():
                return None
        k = int(rng.choice(np.flatnonzero(ok)))
        return float(xs[k]), float(ys[k])


@dataclass
class GoalRecord:
    """One goal of a soak (times in s since the soak's start, wall clock; positions in m, map frame)."""

    index: int
    x: float
    y: float
    #: "go" (driven to its end), "cancel" (canceled midway by the mission), "preempt" (replaced by a new goal)
    plan: str
    t_sent: float
    distance_m: float = 0.0
    #: succeeded, aborted, canceled, rejected, or "" while it has none
    status: str = ""
    reason: str = ""
    t_end: float | None = None
    #: the true distance from the goal when its result came (m): a success the pose estimate only believed in
    #: is far from it
    final_error_m: float | None = None

    @property
    def duration_s(self) -> float | None:
        return None if self.t_end is None else self.t_end - self.t_sent


@dataclass
class SoakLog:
    """What a soak gathers as it runs (see :func:`summarize`)."""

    goals: list[GoalRecord] = field(default_factory=list)
    #: per sample: t (s), per process {rss_mb, cpu_s, threads, fds} or None, topic rates (Hz), node stats
    samples: list[dict[str, Any]] = field(default_factory=list)
    #: scan -> command latencies (ms) reported by the navigator, with the time they came (s)
    ticks: list[tuple[float, float]] = field(default_factory=list)
    #: process deaths, hangs, kidnaps, restarts, bumps: {"t", "what", "detail"}
    events: list[dict[str, Any]] = field(default_factory=list)
    #: each injected fault and what was measured after it
    faults: list[dict[str, Any]] = field(default_factory=list)

    def event(self, t: float, what: str, detail: str = "") -> None:
        self.events.append({"t": round(t, 3), "what": what, "detail": detail})


def rss_growth(samples: list[dict[str, Any]], name: str, warm_s: float) -> float | None:
    """The share process ``name``'s resident memory grew from its first sample at or after ``warm_s`` to its
    last (None without two such samples)."""
    rss = [(s["t"], s["procs"][name]["rss_mb"]) for s in samples if s["procs"].get(name)]
    after = [r for t, r in rss if t >= warm_s]
    if len(after) < 2 or after[0] <= 0:
        return None
    return float(after[-1]) / float(after[0]) - 1.0


def summarize(log: SoakLog, duration_s: float, names: list[str]) -> dict[str, Any]:
    """The soak's summary: ``goals`` sent, ``goals_without_result``, ``node_deaths``, ``hangs``, ``success_rate``
    (goals planned to be driven to their end that succeeded, of those; the goal the soak's end cut is not
    counted, nor one whose navigator an injected fault killed) and ``success_rate_true`` (the same by the true
    pose), per process ``rss_growth`` (the share its memory grew after ``min(5 min, a sixth of the soak)``) and
    the spread of its thread and descriptor counts, ``tick_p99_ms`` / ``tick_max_ms`` (scan -> command over the
    whole soak), the outcomes by plan."""
    goals = log.goals
    driven = [g for g in goals if g.plan == "go" and g.status and g.reason not in (ENDED, FAULTED)]
    warm = min(WARM_UP_S, duration_s / 6.0)
    lat = sorted(v for _, v in log.ticks)
    per_proc: dict[str, Any] = {}
    for name in names:
        # threads and descriptors of a process that has been up a while (one starting up has fewer)
        mine = [s["procs"][name] for s in log.samples if s["procs"].get(name) and s["t"] >= warm]
        rows = [r for r in mine if r.get("up_s", 1e9) >= SETTLED_S]
        per_proc[name] = {
            "rss_growth": rss_growth(log.samples, name, warm),
            "rss_mb_last": rows[-1]["rss_mb"] if rows else None,
            "threads_min_max": [min(r["threads"] for r in rows), max(r["threads"] for r in rows)] if rows else None,
            "fds_min_max": [min(r["fds"] for r in rows), max(r["fds"] for r in rows)] if rows else None,
        }
    outcomes: dict[str, dict[str, int]] = {}
    for g in goals:
        by = outcomes.setdefault(g.plan, {})
        by[g.status or "none"] = by.get(g.status or "none", 0) + 1
    return {
        "duration_s": round(duration_s, 1),
        "goals": len(goals),
        "goals_without_result": sum(1 for g in goals if not g.status),
        "node_deaths": sum(1 for e in log.events if e["what"] == "death"),
        "hangs": sum(1 for e in log.events if e["what"] == "hang"),
        "kidnaps": sum(1 for e in log.events if e["what"] == "kidnap"),
        # succeeded by the navigator's pose estimate, yet more than twice the success radius from the goal by the
        # true pose; and the true distances of the successes
        "false_successes": sum(1 for g in goals if g.status == "succeeded" and not _truly(g)),
        "success_error_m": _spread([g.final_error_m for g in goals if g.status == "succeeded"]),
        "success_rate": (sum(g.status == "succeeded" for g in driven) / len(driven)) if driven else None,
        # the same by the true pose: a success farther than FALSE_SUCCESS_M from its goal is not one
        "success_rate_true": (sum(_truly(g) for g in driven) / len(driven)) if driven else None,
        "outcomes": outcomes,
        "rss_growth": {n: per_proc[n]["rss_growth"] for n in names},
        "rss_growth_after_s": warm,
        "processes": per_proc,
        "tick_samples": len(lat),
        "tick_p50_ms": lat[len(lat) // 2] if lat else None,
        "tick_p99_ms": lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else None,
        "tick_max_ms": lat[-1] if lat else None,
        "faults": [{k: f.get(k) for k in ("fault", "ok", "stopped_after_s", "deadline_s", "next_goal")}
                   for f in log.faults],
    }  # fmt: skip


def _truly(g: GoalRecord) -> bool:
    """Whether ``g`` succeeded by the true pose too (within :data:`FALSE_SUCCESS_M` of its goal)."""
    return g.status == "succeeded" and (g.final_error_m is None or g.final_error_m <= FALSE_SUCCESS_M)


def _spread(values: list[float | None]) -> dict[str, float] | None:
    """Median and max of the values given (None among them left out); None without any."""
    v = sorted(x for x in values if x is not None)
    return {"median": v[len(v) // 2], "max": v[-1]} if v else None


def summary_line(s: dict[str, Any]) -> str:
    """The summary in one line."""

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:+.1f} %"

    rate = (
        "n/a"
        if s["success_rate"] is None
        else f"{s['success_rate']:.3f}, {s['success_rate_true']:.3f} by the true pose"
    )
    tick = "n/a" if s["tick_p99_ms"] is None else f"p99 {s['tick_p99_ms']:.1f} ms, max {s['tick_max_ms']:.1f} ms"
    rss = ", ".join(f"{n} {pct(v)}" for n, v in s["rss_growth"].items())
    return (
        f"soak {s['duration_s'] / 60:.1f} min: {s['goals']} goals ({s['goals_without_result']} without a result), "
        f"success {rate}, {s['node_deaths']} deaths, "
        f"{s['hangs']} hangs, {s['kidnaps']} kidnaps; tick {tick}; "
        f"RSS after {s['rss_growth_after_s']:.0f} s: {rss}"
    )


def to_json(log: SoakLog, summary: dict[str, Any], setup: dict[str, Any]) -> dict[str, Any]:
    """The whole record as plain JSON: the setup, the summary, every goal, sample, event and tick."""
    goals = [{**asdict(g), "duration_s": g.duration_s} for g in log.goals]
    ticks = [[round(t, 3), round(v, 3)] for t, v in log.ticks]
    return {"setup": setup, "summary": summary, "goals": goals, "events": log.events, "faults": log.faults,
            "samples": log.samples, "ticks": ticks}  # fmt: skip


def plot_soak(data: dict[str, Any], path: str) -> None:
    """soak.png: each process's memory over time, the scan -> command latency, and each goal's outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.io import atomic_path

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    samples = data["samples"]
    for name in data["setup"]["processes"]:
        pts = [(s["t"] / 60, s["procs"][name]["rss_mb"]) for s in samples if s["procs"].get(name)]
        if pts:
            axes[0].plot(*zip(*pts, strict=True), label=name)
    axes[0].set_ylabel("RSS (MB)")
    axes[0].legend(loc="upper left", fontsize=8)
    ticks = np.asarray(data["ticks"], dtype=float).reshape(-1, 2)
    if len(ticks):
        axes[1].plot(ticks[:, 0] / 60, ticks[:, 1], ".", ms=1.5, color="tab:gray")
    s = data["summary"]
    if s["tick_p99_ms"] is not None:
        axes[1].axhline(s["tick_p99_ms"], color="tab:red", lw=0.8, label=f"p99 {s['tick_p99_ms']:.1f} ms")
        axes[1].legend(loc="upper left", fontsize=8)
    axes[1].set_ylabel("scan -> cmd (ms)")
    colors = {"succeeded": "tab:green", "aborted": "tab:red", "canceled": "tab:orange", "rejected": "black"}
    for g in data["goals"]:
        end = g["t_end"] if g["t_end"] is not None else s["duration_s"]
        axes[2].plot([g["t_sent"] / 60, end / 60], [g["index"]] * 2, color=colors.get(g["status"], "tab:purple"))
    for e in data["events"]:
        if e["what"] in ("kidnap", "death", "hang"):
            axes[2].axvline(e["t"] / 60, color="tab:blue" if e["what"] == "kidnap" else "tab:red", lw=0.6, ls=":")
    axes[2].set_ylabel("goal (green ok, red aborted,\norange canceled; dotted: kidnaps)")
    axes[2].set_xlabel("minutes")
    fig.suptitle(summary_line(s)[:110], fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
