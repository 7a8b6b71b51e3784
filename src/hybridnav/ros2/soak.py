"""``hybridnav soak``: the robot's day on ROS 2, measured.

The simulator (``ros2 sim --continuous``: the robot lives on), the navigator (``ros2 navigate`` with the builtin
AMCL, a command on every scan, its figures on ``~/stats`` every second) and, with ``slam``, the live SLAM node
(``ros2 slam``, its map on ``/slam/map`` in a frame of its own) run as separate processes; this process is the
mission client. For ``minutes`` of wall clock it sends NavigateToPose goals to random reachable points, cancels a
share of them midway and preempts another share with a new goal, kidnaps the robot every ``kidnap_every_s`` (the
simulator teleports it; the true pose goes out on ``/initialpose`` after ``kidnap_delay_s``, as an operator would
give it), and every ``sample_every_s`` samples each process (``/proc``: memory, CPU, threads, descriptors) and the
topics' rates. A process that dies is recorded and started again; a navigator that stops commanding while the
scans flow is a hang. ``faults`` kill the simulator or the navigator with SIGKILL mid-goal and check what the
other side does (:mod:`hybridnav.ros2.soak_faults`). Outputs: ``soak.json``, ``soak.png``
(:mod:`hybridnav.node.soak`) and a one-line summary.
"""

from __future__ import annotations

import json
import logging
import math
import pathlib
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.errors import HybridnavError
from hybridnav.node.soak import ENDED, GoalRecord, GoalSampler, SoakLog, proc_sample

log = logging.getLogger(__name__)


class SoakError(HybridnavError):
    """A process of the soak did not come up (its log says why)."""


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


class Managed:
    """A ``hybridnav`` command in a process of its own, its output to ``log``."""

    def __init__(self, name: str, args: list[str], log_path: pathlib.Path) -> None:
        self.name, self.args, self.log_path = name, args, log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self.started = 0.0

    def start(self) -> None:
        f = open(self.log_path, "ab")  # noqa: SIM115 - handed to the process, closed when it ends
        self.proc = subprocess.Popen([sys.executable, "-m", "hybridnav.cli", *self.args], stdout=f,
                                     stderr=subprocess.STDOUT)  # fmt: skip
        f.close()
        self.starts += 1
        self.started = time.monotonic()

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def dead(self) -> bool:
        return self.proc is not None and self.proc.poll() is not None

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)

    def stop(self) -> None:
        """SIGINT (a node's clean exit: zero commands, the SLAM map written), SIGKILL after 20 s."""
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(2)
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()


class Mission:
    """The mission client and the monitor of one soak (see the module docstring)."""

    def __init__(self, spec: SoakSpec, out: pathlib.Path) -> None:
        from hybridnav.ros2 import action as A
        from hybridnav.ros2 import msgs as M
        from hybridnav.ros2.transport import LATCHED, SENSOR, Ros2Node
        from hybridnav.world.registry import load_map

        self.spec, self.out, self.A, self.M = spec, out, A, M
        self.rng = np.random.default_rng(spec.seed)
        self.log = SoakLog()
        self.sampler = GoalSampler(load_map(spec.map))
        self.node = Ros2Node("hybridnav_soak")
        self.client = A.NavigateToPoseClient(self.node)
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
        self.node.subscribe("/hybridnav_sim/status", M.String, self._on_status, LATCHED)
        self.node.subscribe("/hybridnav_navigator/stats", M.String, self._on_stats)
        self.node.subscribe("/scan", M.LaserScan, self._on_scan, SENSOR)
        self.node.subscribe("/odom", M.Odometry, lambda m: self._count("odom"))
        self.node.subscribe("/cmd_vel", M.Twist, self._on_cmd)
        self.teleport = self.node.publisher("/hybridnav_sim/teleport", M.PoseStamped)
        self.initialpose = self.node.publisher("/initialpose", M.PoseWithCovarianceStamped)
        self.procs = soak_processes(spec, out)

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
        p = {"use_sim_time": "true", "localization": "builtin", "publish_on_scan": "true", "stats_period_s": "1.0",
             "method": s.method, "initial_x": f"{pose[0]:.4f}", "initial_y": f"{pose[1]:.4f}",
             "initial_yaw": f"{pose[2]:.4f}", **({"robot": s.robot} if s.robot else {})}  # fmt: skip
        return ["ros2", "navigate", *[a for k, v in p.items() for a in ("-p", f"{k}:={v}")]]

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
        """/initialpose at ``pose`` (map frame), as RViz2's 2D Pose Estimate gives it."""
        M = self.M
        cov = [0.0] * 36
        cov[0] = cov[7] = std_m**2
        cov[35] = 0.05**2
        q = M.Quaternion(z=math.sin(pose[2] / 2), w=math.cos(pose[2] / 2))
        msg = M.PoseWithCovarianceStamped(
            header=M.Header(stamp=M.stamp(time.time()), frame_id="map"),
            pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=pose[0], y=pose[1]), orientation=q),
                                      covariance=cov),
        )  # fmt: skip
        for _ in range(10):  # volatile: again for a second, for a reader that matched late
            self.initialpose(msg)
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
        xy = self.sampler.sample(self.rng, (pose[0], pose[1]), [(target[0], target[1], 0.6)])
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
            gid, accepted = self.client.send_goal(xy[0], xy[1], 0.0, timeout_s=30.0)
        except TimeoutError as e:
            rec.status, rec.reason, rec.t_end = "rejected", f"no server: {e}", self.now()
            return rec
        if not accepted:
            rec.status, rec.reason, rec.t_end = "rejected", "rejected by the server", self.now()
            return rec
        rec.gid = gid  # type: ignore[attr-defined]
        threading.Thread(target=self._wait_result, args=(rec, gid), daemon=True).start()
        return rec

    def _wait_result(self, rec: GoalRecord, gid: bytes) -> None:
        got = self.client.result(gid, timeout_s=self.spec.goal_timeout_s + 60.0)
        with self.lock:
            if rec.status:  # already settled (the navigator was killed under it)
                return
            if got is None:
                return
            status, result = got
            if self.truth is not None:
                x, y = self.truth["pose"][:2]
                rec.final_error_m = round(math.hypot(x - rec.x, y - rec.y), 3)
            rec.status = self.A.STATUS_NAMES.get(status, str(status))
            rec.reason = result.error_msg or getattr(rec, "why", "") or rec.status
            rec.t_end = self.now()

    def cancel(self, rec: GoalRecord, why: str) -> None:
        """Cancel ``rec`` (once); its result's reason will say ``why``."""
        if getattr(rec, "why", "") or not hasattr(rec, "gid"):
            return
        rec.why = why  # type: ignore[attr-defined]
        self.client.cancel(rec.gid)  # type: ignore[attr-defined]

    # ------------------------------------------------------------------------------------------ the day

    def kidnap(self) -> None:
        """Teleport the robot to a random reachable free pose; the true pose to /initialpose after the delay."""
        pose = self.true_pose()
        if pose is None:
            return
        xy = self.sampler.sample(self.rng, (pose[0], pose[1]), [])
        if xy is None:
            return
        M = self.M
        yaw = float(self.rng.uniform(-math.pi, math.pi))
        q = M.Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2))
        self.teleport(M.PoseStamped(header=M.Header(stamp=M.stamp(time.time()), frame_id="map"),
                                    pose=M.Pose(position=M.Point(x=xy[0], y=xy[1]), orientation=q)))  # fmt: skip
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
        from hybridnav.ros2.soak_faults import FAULTS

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
            time.sleep(0.1)
        if active is not None and not active.status:
            self.cancel(active, ENDED)
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and any(not g.status for g in self.log.goals):
            time.sleep(0.1)

    def close(self) -> None:
        for p in reversed(list(self.procs.values())):
            p.stop()
        self.node.close()


def soak_processes(spec: SoakSpec, out: pathlib.Path) -> dict[str, Managed]:
    """The simulator, the SLAM node (with ``slam``) and the navigator (its arguments set when it starts)."""
    s = spec
    robot = ["--robot", s.robot] if s.robot else []
    sim = ["ros2", "sim", "--map", s.map, "--seed", str(s.seed), "--continuous", "--no-goal", "--speed",
           str(s.speed), "--odometry-slip", str(s.odometry_slip), *robot]  # fmt: skip
    procs = {"sim": Managed("sim", sim, out / "sim.log")}
    if s.slam:
        procs["slam"] = Managed("slam", ["ros2", "slam", "--out", str(out / "slam"), "-p",
                                         "map_topic:=/slam/map", "-p", "map_frame:=slam_map"],
                                out / "slam.log")  # fmt: skip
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


def run_soak(spec: SoakSpec) -> dict[str, Any]:
    """Run the soak; writes soak.json and soak.png into ``spec.out``; returns the JSON record."""
    from hybridnav.io import atomic_write_text
    from hybridnav.node.soak import plot_soak, summarize, summary_line, to_json

    out = pathlib.Path(spec.out)
    out.mkdir(parents=True, exist_ok=True)
    mission = Mission(spec, out)
    try:
        mission.run()
    finally:
        mission.close()
    from hybridnav.ros2.soak_faults import next_goals

    names = list(mission.procs)
    next_goals(mission.log.faults, mission.log.goals)
    summary = summarize(mission.log, mission.now(), names)
    setup = {"ros": 2, "map": spec.map, "robot": spec.robot or "turtlebot3_burger", "method": spec.method,
             "minutes": spec.minutes, "speed": spec.speed, "slam": spec.slam, "seed": spec.seed,
             "faults": list(spec.faults), "processes": names,
             "starts": {n: p.starts for n, p in mission.procs.items()}}  # fmt: skip
    data = to_json(mission.log, summary, setup)
    atomic_write_text(out / "soak.json", json.dumps(data, indent=1))
    plot_soak(data, str(out / "soak.png"))
    print(summary_line(summary))
    return data
