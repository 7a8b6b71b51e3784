"""The command table: each command (or group of commands) -> the module that defines it and its one-line summary.

``hybridnav --help`` is built from this table alone; a command's module, and whatever it imports, is loaded only when
that command runs or shows its own help (as Git's ``builtin/`` table and Django's management commands do). This
module imports nothing of hybridnav's: keep it that way (``tests/cli/test_lazy.py`` checks it).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Entry:
    """A command or a group: ``attr`` of :mod:`hybridnav.cli`'s ``module`` is a :class:`~hybridnav.cli.shared.Command`
    (a command) or a dict of them (a group: ``hybridnav NAME WHAT``)."""

    module: str
    attr: str
    summary: str

    def load(self) -> Any:
        """The command (or the group's dict of commands), importing its module."""
        return getattr(importlib.import_module(f"hybridnav.cli.{self.module}"), self.attr)


TABLE: dict[str, Entry] = {
    "demo": Entry("run", "DEMO", "the hybrid navigator on map3 and map2: GIFs, trajectory PNGs, summary"),
    "evaluate": Entry("run", "EVALUATE", "seeded closed-loop episodes of a method; metrics with 95 % intervals"),
    "benchmark": Entry("experiments", "BENCHMARK", "the paper's Table 1: every method on every map, the same episodes"),
    "plan": Entry("run", "PLAN", "an A* path on a map's costmap: its length, expansions and time"),
    "train": Entry("train", "TRAIN", "train a policy: SAC, SAC from behavior cloning, BC alone, DAgger or PPO"),
    "sweep": Entry("train", "SWEEP", "a hyperparameter search over the training settings with Ray Tune (ASHA)"),
    "record": Entry("run", "RECORD", "record demonstrations from a scripted expert (.npz)"),
    "teleop": Entry("run", "TELEOP", "drive with the arrow keys in this terminal and record demonstrations"),
    "experiment": Entry(
        "experiments",
        "COMMANDS",
        "the paper's experiments: LiDAR beams and SAC vs SAC+BC; the target position's error; the slope",
    ),
    "detect": Entry("detect", "COMMANDS", "target detection: synthetic data sets, YOLO-v7-tiny training, its mAP"),
    "slam": Entry("mapping", "SLAM", "map construction: a map from a recorded drive (LiDAR + odometry), its accuracy"),
    "explore": Entry("mapping", "EXPLORE", "explore a world in the simulator frontier by frontier, mapping it live"),
    "barn": Entry("barn", "COMMANDS", "BARN: a method on its worlds, by the challenge's protocol and score"),
    "ros": Entry("ros", "ROS1", "ROS 1: the navigator as a node, the simulator as a robot, live SLAM, session bags"),
    "ros2": Entry("ros", "ROS2", "ROS 2 over DDS (no rclpy): the navigator, the simulator, live SLAM, bags"),
    "soak": Entry("soak", "COMMAND", "the robot's day: simulator, navigator and SLAM as ROS processes under a mission"),
    "bench": Entry(
        "bench", "COMMANDS", "speed benchmarks: the simulator, A*, DWA, the detectors, AMCL, training, SLAM, evaluation"
    ),
    "maps": Entry("info", "MAPS", "list the built-in maps (and draw them with --png DIR)"),
    "robots": Entry("info", "ROBOTS", "list the robot profiles (--robot NAME): footprints, limits, sensors"),
}
