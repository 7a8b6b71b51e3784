"""``hybridnav soak``: the robot's day, measured, on ROS 1 or ROS 2 (the ROS side is a :class:`MissionLink`:
:class:`hybridnav.ros2.soak.Ros2Link`, :class:`hybridnav.ros1.soak.Ros1Link`).

The simulator (``sim --continuous``: the robot lives on), the navigator (``navigate`` with the builtin AMCL, a
command on every scan, its figures on ``~stats`` every second) and, with ``slam``, the live SLAM node (``slam``, its
map on ``/slam/map`` in a frame of its own) run as separate processes; this process is the mission client. For
``minutes`` of wall clock it sends goals (NavigateToPose on ROS 2, move_base's action on ROS 1) to random reachable
points, cancels a
share of them midway and preempts another share with a new goal, kidnaps the robot every ``kidnap_every_s`` (the
simulator teleports it; the true pose goes out on ``/initialpose`` after ``kidnap_delay_s``, as an operator would
give it), and every ``sample_every_s`` samples each process (``/proc``: memory, CPU, threads, descriptors) and the
topics' rates. A process that dies is recorded and started again; a navigator that stops commanding while the
scans flow is a hang. ``faults`` kill the simulator or the navigator with SIGKILL mid-goal and check what the
other side does (:mod:`hybridnav.node.soak_faults`). Outputs: ``soak.json``, ``soak.png``
(:mod:`hybridnav.node.soak`) and a one-line summary.
"""

from __future__ import annotations

import json
import logging
import math
import pathlib
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hybridnav.node.managed import Managed, SoakError
from hybridnav.node.soak import ENDED, TARGET_CLEAR_M, GoalRecord, GoalSampler, SoakLog, proc_sample

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SoakSpec:
    """A soak's settings (times in s of wall clock unless said)."""

    minutes: float = 30.0
    map: str = "map2"
    robot: str | None = None
    seed: int = 0
    out: str = "runs/soak"
    slam: bool = False
    #: the simulator's speed (times real time)
    speed: float = 1.0
    method: str = "hybrid"
    kidnap_every_s: float = 180.0
    kidnap_delay_s: float = 2.0
    cancel_share: float = 0.10
    preempt_share: float = 0.05
    #: a goal with no result after this long is canceled (its reason says so)
    goal_timeout_s: float = 120.0
    sample_every_s: float = 5.0
    #: the wheel odometry's slip (fractional std of v and w per step)
    odometry_slip: float = 0.02
    #: faults to inject mid-goal: "kill-sim", "kill-nav"
    faults: tuple[str, ...] = ()
    #: the ROS version (the link's)
    ros: int = 2


class MissionLink(Protocol):
    """The mission's side of one ROS version: its node's subscriptions and publishers, the goal action's client and
    the commands that start the other processes. Poses in the map frame (m, rad)."""

    ros: int

    def subscribe(self, topic: str, kind: str, callback: Callable[[Any], None], qos: str = "reliable") -> None:
        """``kind``: String, LaserScan, Odometry or Twist; ``qos``: reliable, latched or sensor (ROS 2's)."""

    def teleport(self, x: float, y: float, yaw: float) -> None:
        """Ask the simulator to put the robot at the pose (its teleport topic)."""

    def initial_pose(self, x: float, y: float, yaw: float, covariance: list[float]) -> None:
        """One /initialpose message (the mission repeats it)."""

    def send_goal(self, x: float, y: float, timeout_s: float) -> tuple[Any, bool]:
        """Send a goal; its handle and whether the server accepted it (TimeoutError: no server)."""

    def result(self, handle: Any, timeout_s: float) -> tuple[str, str] | None:
        """Wait for the goal's end: (succeeded / aborted / canceled / rejected, the server's text), or None."""

    def cancel(self, handle: Any) -> None:
        """Ask the server to cancel the goal."""

    def command(self, what: str, params: dict[str, str], flags: list[str]) -> list[str]:
        """The ``hybridnav`` command line of process ``what`` (sim, navigator, slam) with node parameters and
        flags."""

    def close(self) -> None: ...


class Mission:
    """The mission client and the monitor of one soak (see the module docstring)."""

    def __init__(self, spec: SoakSpec, out: pathlib.Path, link: MissionLink) -> None:
        from hybridnav.world.registry import load_map

        self.spec, self.out, self.link = spec, out, link
        self.rng = np.random.default_rng(spec.seed)
        self.log = SoakLog()
        self.sampler = GoalSampler(load_map(spec.map))
        self.lock = threading.Lock()
        self.truth: dict[str, Any] | None = None
        self.stats: dict[str, Any] = {}
        self.counts = {"scan": 0, "cmd_vel": 0, "odom": 0, "stats": 0}
        self.last = {"scan": 0.0, "cmd_vel": 0.0}
        self.last_cmd = (0.0, 0.0)
        #: the newest commands seen: (monotonic time, v, w)
        self.cmd_log: deque[tuple[float, float, float]] = deque(maxlen=2000)
        #: the newest applied commands the simulator reported: (monotonic time, v, w)
        self.applied_log: deque[tuple[float, float, float]] = deque(maxlen=2000)
        self.scan_log: deque[float] = deque(maxlen=2000)
        self.t0 = time.monotonic()
        link.subscribe("/hybridnav_sim/status", "String", self._on_status, "latched")
        link.subscribe("/hybridnav_navigator/stats", "String", self._on_stats)
        link.subscribe("/scan", "LaserScan", self._on_scan, "sensor")
        link.subscribe("/odom", "Odometry", lambda m: self._count("odom"))
        link.subscribe("/cmd_vel", "Twist", self._on_cmd)
        self.procs = soak_processes(spec, out, link)

    # ------------------------------------------------------------------------------------------ inputs

    def now(self) -> float:
        return time.monotonic() - self.t0

    def _count(self, what: str) -> None:
        with self.lock:
            self.counts[what] += 1
            if what in self.last:
                self.last[what] = time.monotonic()

    def _on_scan(self, m: Any) -> None:
        self._count("scan")
        with self.lock:
            self.scan_log.append(time.monotonic())

    def _on_cmd(self, m: Any) -> None:
        self._count("cmd_vel")
        with self.lock:
            self.last_cmd = (float(m.linear.x), float(m.angular.z))
            self.cmd_log.append((time.monotonic(), *self.last_cmd))

    def _on_status(self, m: Any) -> None:
        status = json.loads(m.data)
        with self.lock:
            self.truth = status
            v, w = status.get("cmd", (0.0, 0.0))
            self.applied_log.append((time.monotonic(), float(v), float(w)))

    def _on_stats(self, m: Any) -> None:
        s = json.loads(m.data)
        t = self.now()
        with self.lock:
            self.counts["stats"] += 1
            self.stats = {k: v for k, v in s.items() if k != "latency_ms"}
            self.log.ticks.extend((t, float(v)) for v in s.get("latency_ms", []))

    def true_pose(self) -> tuple[float, float, float] | None:
        with self.lock:
            return None if self.truth is None else tuple(self.truth["pose"])  # type: ignore[return-value]

    # ------------------------------------------------------------------------------------------ processes

    def navigator_args(self, pose: tuple[float, float, float]) -> list[str]:
        s = self.spec
        # the reach: the simulator's success radius (the ROS 1 node's default is 0.2 m, for a target object)
        p = {"use_sim_time": "true", "localization": "builtin", "publish_on_scan": "true", "stats_period_s": "1.0",
             "method": s.method, "reach_m": "0.3", "initial_x": f"{pose[0]:.4f}", "initial_y": f"{pose[1]:.4f}",
             "initial_yaw": f"{pose[2]:.4f}", **({"robot": s.robot} if s.robot else {})}  # fmt: skip
        return self.link.command("navigator", p, [])

    def wait_truth(self, timeout_s: float = 60.0, after: float = -1.0) -> tuple[float, float, float]:
        """The simulator's true pose, once a status newer than sim time ``after`` arrived."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if self.truth is not None and float(self.truth["t"]) > after:
                    return tuple(self.truth["pose"])  # type: ignore[return-value]
            time.sleep(0.05)
        raise SoakError(f"the simulator published no status within {timeout_s:.0f} s (see {self.out / 'sim.log'})")

    def start_all(self) -> None:
        self.procs["sim"].start()
        pose = self.wait_truth()
        if "slam" in self.procs:
            self.procs["slam"].start()
        nav = self.procs["navigator"]
        nav.args = self.navigator_args(pose)
        nav.start()
        self.await_navigator()

    def await_navigator(self) -> None:
        """Wait until the navigator commands (zero while idle: it is up and subscribed), and a second for the
        latched map to reach it."""
        nav = self.procs["navigator"]
        deadline = time.monotonic() + 90.0
        while not self.navigator_up():
            if time.monotonic() > deadline or nav.dead():
                raise SoakError(f"the navigator did not come up (see {self.out / 'navigator.log'})")
            time.sleep(0.1)
        time.sleep(1.0)

    def give_pose(self, pose: tuple[float, float, float], std_m: float = 0.05) -> None:
        """/initialpose at ``pose`` (map frame), as RViz's 2D Pose Estimate gives it."""
        cov = [0.0] * 36
        cov[0] = cov[7] = std_m**2
        cov[35] = 0.05**2
        for _ in range(10):  # volatile: again for a second, for a reader that matched late
            self.link.initial_pose(pose[0], pose[1], pose[2], cov)
            time.sleep(0.1)

    def check_processes(self) -> None:
        """A dead process is recorded and started again (a navigator with the true pose, as after a kidnap)."""
        for name, p in self.procs.items():
            if not p.dead():
                continue
            code = p.proc.returncode if p.proc is not None else None
            self.log.event(self.now(), "death", f"{name} exited with {code}")
            log.warning("soak: %s died (exit %s); starting it again", name, code)
            self.restart(name)

    def restart(self, name: str) -> None:
        p = self.procs[name]
        if name == "navigator":
            pose = self.true_pose() or self.wait_truth()
            p.args = self.navigator_args(pose)
            with self.lock:
                self.last["cmd_vel"] = 0.0  # a node starting up is not hanging: watched from its first command
        p.start()
        self.log.event(self.now(), "restart", name)
        if name == "navigator":
            self.await_navigator()
        if name == "sim":  # a new episode: the robot is where it starts; tell the navigator so
            with self.lock:
                self.truth = None
            self.give_pose(self.wait_truth())

    # ------------------------------------------------------------------------------------------ goals

    def new_goal(self) -> GoalRecord | None:
        """Draw and send the next goal (its plan drawn too); None when the map has no reachable point now."""
        pose = self.true_pose()
        if pose is None:
            return None
        with self.lock:
            target = (self.truth or {}).get("goal", [1e9, 1e9])
        xy = self.sampler.sample(self.rng, (pose[0], pose[1]), [(target[0], target[1], TARGET_CLEAR_M)])
        if xy is None:
            return None
        u = self.rng.random()
        plan = (
            "cancel"
            if u < self.spec.cancel_share
            else "preempt"
            if u < self.spec.cancel_share + self.spec.preempt_share
            else "go"
        )
        rec = GoalRecord(
            len(self.log.goals), xy[0], xy[1], plan, self.now(), math.hypot(xy[0] - pose[0], xy[1] - pose[1])
        )
        self.log.goals.append(rec)
        try:
            gid, accepted = self.link.send_goal(xy[0], xy[1], timeout_s=30.0)
        except TimeoutError as e:
            rec.status, rec.reason, rec.t_end = "rejected", f"no server: {e}", self.now()
            return rec
        if not accepted:
            rec.status, rec.reason, rec.t_end = "rejected", "rejected by the server", self.now()
            return rec
        rec.gid = gid  # type: ignore[attr-defined]
        threading.Thread(target=self._wait_result, args=(rec, gid), daemon=True).start()
        return rec

    def _wait_result(self, rec: GoalRecord, gid: Any) -> None:
        got = self.link.result(gid, timeout_s=self.spec.goal_timeout_s + 60.0)
        with self.lock:
            if rec.status:  # already settled (the navigator was killed under it)
                return
            if got is None:
                return
            status, text = got
            if self.truth is not None:
                x, y = self.truth["pose"][:2]
                rec.final_error_m = round(math.hypot(x - rec.x, y - rec.y), 3)
            rec.status = status
            why = getattr(rec, "why", "")  # the mission's own reason for a goal it canceled or replaced
            rec.reason = (why or text if status == "canceled" else text or why) or status
            rec.t_end = self.now()

    def cancel(self, rec: GoalRecord, why: str) -> None:
        """Cancel ``rec`` (once); its result's reason will say ``why``."""
        if getattr(rec, "why", "") or not hasattr(rec, "gid"):
            return
        rec.why = why  # type: ignore[attr-defined]
        self.link.cancel(rec.gid)  # type: ignore[attr-defined]

    # ------------------------------------------------------------------------------------------ the day

    def kidnap(self) -> None:
        """Teleport the robot to a random reachable free pose; the true pose to /initialpose after the delay."""
        pose = self.true_pose()
        if pose is None:
            return
        xy = self.sampler.sample(self.rng, (pose[0], pose[1]), [])
        if xy is None:
            return
        yaw = float(self.rng.uniform(-math.pi, math.pi))
        self.link.teleport(xy[0], xy[1], yaw)
        self.log.event(self.now(), "kidnap", f"to ({xy[0]:.2f}, {xy[1]:.2f}, {yaw:.2f})")
        time.sleep(self.spec.kidnap_delay_s)
        after = self.true_pose()
        if after is not None:
            self.give_pose(after)

    def navigator_up(self) -> bool:
        """Whether the navigator has been commanding in the last second (not starting up, not dead)."""
        with self.lock:
            return time.monotonic() - self.last["cmd_vel"] < 1.0

    def run(self) -> None:
        """The mission, until ``minutes`` have passed."""
        from hybridnav.node.soak_faults import FAULTS

        spec = self.spec
        self.start_all()
        start = self.now()
        end = start + 60.0 * spec.minutes
        # the faults spread over the first half and more, so that goals follow the last one
        faults = [(start + (k + 1) * (end - start) / (len(spec.faults) + 2), f) for k, f in enumerate(spec.faults)]
        active: GoalRecord | None = None
        act_at = 0.0
        next_kidnap = start + spec.kidnap_every_s
        next_sample = last_sample = start
        state: dict[str, Any] = {}
        while self.now() < end:
            self.check_processes()
            check_hang(self, state)
            if active is not None and active.status:
                active = None
            if active is None:
                active = self.new_goal()
                act_at = float(self.rng.uniform(2.0, 8.0))
                if active is None and not state.get("idle"):
                    state["idle"] = True
                    self.log.event(self.now(), "idle", "no reachable goal could be drawn from the robot's pose")
                elif active is not None:
                    state["idle"] = False
            else:
                age = self.now() - active.t_sent
                if active.plan == "cancel" and age >= act_at:
                    self.cancel(active, "canceled by the mission midway")
                elif active.plan == "preempt" and age >= act_at and not getattr(active, "why", ""):
                    active.why = "preempted by a new goal"  # type: ignore[attr-defined]
                    active = self.new_goal() or active
                elif age > spec.goal_timeout_s:
                    self.cancel(active, f"no result within {spec.goal_timeout_s:.0f} s")
            if faults and self.now() >= faults[0][0] and active is not None and not active.status:
                _, name = faults.pop(0)
                self.log.faults.append(FAULTS[name](self, active))
            if self.now() >= next_kidnap and self.navigator_up():
                self.kidnap()
                next_kidnap = self.now() + spec.kidnap_every_s
            if self.now() >= next_sample:
                sample(self, self.now() - last_sample)
                last_sample, next_sample = self.now(), self.now() + spec.sample_every_s
                if len(self.log.samples) % max(1, round(60.0 / spec.sample_every_s)) == 0:  # about once a minute
                    # stderr itself: rospy takes over the logging module's handlers in a ROS 1 soak
                    print(progress_line(self.log, self.now() - start, end - start), file=sys.stderr, flush=True)
            time.sleep(0.1)
        if active is not None and not active.status:
            self.cancel(active, ENDED)
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and any(not g.status for g in self.log.goals):
            time.sleep(0.1)

    def close(self) -> None:
        for p in reversed(list(self.procs.values())):
            p.stop()
        self.link.close()


def soak_processes(spec: SoakSpec, out: pathlib.Path, link: MissionLink) -> dict[str, Managed]:
    """The simulator, the SLAM node (with ``slam``) and the navigator (its arguments set when it starts)."""
    s = spec
    robot = ["--robot", s.robot] if s.robot else []
    sim = link.command("sim", {}, ["--map", s.map, "--seed", str(s.seed), "--continuous", "--speed", str(s.speed),
                                   "--odometry-slip", str(s.odometry_slip), *robot])  # fmt: skip
    procs = {"sim": Managed("sim", sim, out / "sim.log")}
    if s.slam:
        slam = link.command("slam", {"map_topic": "/slam/map", "map_frame": "slam_map"}, ["--out", str(out / "slam")])
        procs["slam"] = Managed("slam", slam, out / "slam.log")
    procs["navigator"] = Managed("navigator", [], out / "navigator.log")
    return procs


def sample(m: Mission, dt: float) -> None:
    """One sample of every process (``/proc``), the topics' rates over ``dt`` (s) and the node's figures."""
    with m.lock:
        counts = dict(m.counts)
        for k in m.counts:
            m.counts[k] = 0
        stats = dict(m.stats)
    procs: dict[str, Any] = {}
    for name, p in m.procs.items():
        got = proc_sample(p.pid) if p.pid is not None and not p.dead() else None
        procs[name] = None if got is None else {**got, "up_s": round(time.monotonic() - p.started, 1)}
    rates = {k: round(v / max(dt, 1e-9), 2) for k, v in counts.items()}
    m.log.samples.append({"t": round(m.now(), 2), "procs": procs, "rates_hz": rates, "node": stats})


def progress_line(log: SoakLog, done_s: float, total_s: float) -> str:
    """How far the soak is: minutes, goals and their outcomes so far, events, the latency's p99, the time left."""
    ended = [g for g in log.goals if g.status]
    ok = sum(g.status == "succeeded" for g in ended)
    lat = sorted(v for _, v in log.ticks)
    p99 = f"{lat[min(len(lat) - 1, int(0.99 * len(lat)))]:.1f} ms" if lat else "n/a"
    events = {w: sum(e["what"] == w for e in log.events) for w in ("kidnap", "death", "hang")}
    return (f"soak {done_s / 60:.1f}/{total_s / 60:.0f} min: {len(log.goals)} goals, {len(ended)} ended, {ok} "
            f"succeeded; {events['kidnap']} kidnaps, {events['death']} deaths, {events['hang']} hangs; tick p99 {p99}; "
            f"{max(0.0, total_s - done_s) / 60:.1f} min left")  # fmt: skip


def check_hang(m: Mission, state: dict[str, Any]) -> None:
    """A navigator that commands nothing for 3 s while the scans flow hangs (one event per silence)."""
    now = time.monotonic()
    with m.lock:
        scans_flow = now - m.last["scan"] < 1.0
        silent = now - m.last["cmd_vel"] > 3.0 and m.last["cmd_vel"] > 0
    if scans_flow and silent and not m.procs["navigator"].dead():
        if not state.get("hanging"):
            state["hanging"] = True
            m.log.event(m.now(), "hang", "no /cmd_vel for 3 s while /scan arrives")
    else:
        state["hanging"] = False


def run_soak(spec: SoakSpec, make_link: Callable[[pathlib.Path], MissionLink]) -> dict[str, Any]:
    """Run the soak over the link ``make_link(out)`` gives; writes soak.json and soak.png into ``spec.out``; returns
    the JSON record."""
    from hybridnav.io import atomic_write_text
    from hybridnav.node.soak import plot_soak, summarize, summary_line, to_json

    out = pathlib.Path(spec.out)
    out.mkdir(parents=True, exist_ok=True)
    link = make_link(out)
    try:
        mission = Mission(spec, out, link)
    except BaseException:
        link.close()
        raise
    stopped: KeyboardInterrupt | None = None
    try:
        mission.run()
    except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: the processes stopped, the records so far written
        stopped = e
    finally:
        mission.close()
    from hybridnav.node.soak_faults import next_goals

    names = list(mission.procs)
    next_goals(mission.log.faults, mission.log.goals)
    summary = summarize(mission.log, mission.now(), names)
    setup = {"ros": spec.ros, "map": spec.map, "robot": spec.robot or "turtlebot3_burger", "method": spec.method,
             "minutes": spec.minutes, "speed": spec.speed, "slam": spec.slam, "seed": spec.seed,
             "faults": list(spec.faults), "processes": names,
             "starts": {n: p.starts for n, p in mission.procs.items()}}  # fmt: skip
    data = to_json(mission.log, summary, setup)
    data["setup"]["interrupted"] = stopped is not None
    atomic_write_text(out / "soak.json", json.dumps(data, indent=1))
    plot_soak(data, str(out / "soak.png"))
    print(summary_line(summary))
    if stopped is not None:
        raise stopped
    return data
