"""``hybridnav soak``: the navigator's day on ROS 1 or ROS 2, with goals, cancels, preemptions, kidnaps and
faults."""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from typing import Annotated, Literal

from hybridnav.cli.shared import Command, OneMap, RobotFlag, Seeded, frozen
from hybridnav.config import Range
from hybridnav.extras import Need, need


@frozen
class SoakCmd(Seeded, OneMap, RobotFlag):
    """Run the simulator, the navigator (and with --slam the live SLAM node) as separate ROS processes (ROS 1: on a
    roscore of the soak's own) and a mission client for --minutes of wall clock: random reachable goals (10 %
    canceled midway, 5 % preempted), a kidnap every --kidnap-every seconds, every process sampled (memory, CPU,
    threads, descriptors) with the topics' rates and the navigator's scan-to-command latency; soak.json, soak.png
    and a one-line summary. Exit 1 when a goal ended without a result, a node died, hung, or an injected fault was
    not handled."""

    #: minutes of wall clock
    minutes: Annotated[float, Range(0.1, 10_000.0)] = 30.0
    #: the ROS version (2: DDS, NavigateToPose goals; 1: a roscore of its own, move_base action goals)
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
    from hybridnav.node.mission import MissionLink, SoakSpec, run_soak

    make_link: Callable[[pathlib.Path], MissionLink]
    if spec.ros == 1:
        from hybridnav.ros1.soak import Ros1Link, require_ros1

        require_ros1()
        make_link = Ros1Link
    else:
        from hybridnav.ros2.soak import Ros2Link

        make_link = Ros2Link
    data = run_soak(
        SoakSpec(
            minutes=spec.minutes, map=spec.map, robot=spec.robot, seed=spec.seed, out=spec.out, slam=spec.slam,
            speed=spec.speed, method=spec.method, kidnap_every_s=spec.kidnap_every, faults=tuple(spec.faults),
            ros=spec.ros,
        ),
        make_link,
    )  # fmt: skip
    s = data["summary"]
    bad = s["goals_without_result"] or s["node_deaths"] or s["hangs"] or not all(f["ok"] for f in s["faults"])
    return 1 if bad else 0


def soak_needs(spec: SoakCmd) -> list[Need]:
    """On ROS 2 the DDS binding (ROS 1 is checked when it runs), with --slam the SLAM node's gtsam."""
    return ([need("ros2", "cyclonedds")] if spec.ros == 2 else []) + ([need("slam", "gtsam")] if spec.slam else [])


COMMAND = Command(SoakCmd, run_soak_cmd, soak_needs)
