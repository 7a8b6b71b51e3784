"""``hybridnav soak``: the navigator's day on ROS 2, with goals, cancels, preemptions, kidnaps and faults."""

from __future__ import annotations

from typing import Annotated, Literal

from hybridnav.cli.shared import Command, OneMap, RobotFlag, Seeded, frozen
from hybridnav.config import ConfigError, Range


@frozen
class SoakCmd(Seeded, OneMap, RobotFlag):
    """Run the simulator, the navigator (and with --slam the live SLAM node) as separate ROS 2 processes and a
    mission client for --minutes of wall clock: random reachable goals (10 % canceled midway, 5 % preempted), a
    kidnap every --kidnap-every seconds, every process sampled (memory, CPU, threads, descriptors) with the
    topics' rates and the navigator's scan-to-command latency; soak.json, soak.png and a one-line summary. Exit 1
    when a goal ended without a result, a node died, hung, or an injected fault was not handled."""

    #: minutes of wall clock
    minutes: Annotated[float, Range(0.1, 10_000.0)] = 30.0
    #: the ROS version (2: DDS; the ROS 1 soak is not available yet)
    ros: Annotated[int, Range(1, 2)] = 2
    #: also run the live SLAM node on the scans (its map on /slam/map)
    slam: bool = False
    #: the navigator's method
    method: str = "hybrid"
    #: the simulator's speed (times real time)
    speed: Annotated[float, Range(0.1, 20.0)] = 1.0
    #: seconds between kidnaps
    kidnap_every: Annotated[float, Range(5.0, 1e6)] = 180.0
    #: faults to inject mid-goal, spread over the soak: kill-sim, kill-nav
    faults: tuple[Literal["kill-sim", "kill-nav"], ...] = ()
    #: the output folder
    out: str = "runs/soak"


def run_soak_cmd(spec: SoakCmd) -> int:
    from hybridnav.cli.ros import _need_cyclonedds

    if spec.ros == 1:
        raise ConfigError("soak --ros 1 is not available yet: run it on ROS 2 (--ros 2), the same navigator core")
    _need_cyclonedds()
    from hybridnav.ros2.soak import SoakSpec, run_soak

    data = run_soak(
        SoakSpec(
            minutes=spec.minutes, map=spec.map, robot=spec.robot, seed=spec.seed, out=spec.out, slam=spec.slam,
            speed=spec.speed, method=spec.method, kidnap_every_s=spec.kidnap_every, faults=tuple(spec.faults),
        )
    )  # fmt: skip
    s = data["summary"]
    bad = s["goals_without_result"] or s["node_deaths"] or s["hangs"] or not all(f["ok"] for f in s["faults"])
    return 1 if bad else 0


COMMAND = Command(SoakCmd, run_soak_cmd)
