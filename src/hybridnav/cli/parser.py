"""The ``hybridnav`` command line: parse the flags into the command's typed spec, run its handler.

Each group of commands lives in its own module with its specs and handlers (:mod:`hybridnav.cli.run`,
:mod:`~hybridnav.cli.experiments`, :mod:`~hybridnav.cli.train`, :mod:`~hybridnav.cli.bench`,
:mod:`~hybridnav.cli.mapping`, :mod:`~hybridnav.cli.ros`, :mod:`~hybridnav.cli.detect`,
:mod:`~hybridnav.cli.info`, :mod:`~hybridnav.cli.barn`); the flags several commands share are
:mod:`hybridnav.cli.shared`'s bases.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import logging
import pathlib
import sys
from collections.abc import Sequence
from typing import Any

from hybridnav.cli.shared import Command
from hybridnav.io import atomic_write_text

GROUPS: dict[str, str] = {
    "barn": "the BARN navigation benchmark: a method on its worlds by the challenge's protocol and score",
    "bench": "speed benchmarks: the simulator, A*, DWA, the detectors, AMCL, training, SLAM, evaluation",
    "detect": "target detection: synthetic data sets, YOLO-v7-tiny training and evaluation",
    "experiment": "the paper's experiments: LiDAR beams and SAC vs SAC+BC; the target position's error; the slope",
    "ros": "ROS 1: the navigator as a node, the simulator as a robot, session bags",
    "ros2": "ROS 2 over DDS (no rclpy): the navigator as a node, the simulator as a robot, bags",
    "slam": "map construction: an occupancy-grid map from a recorded drive (LiDAR + odometry), and its accuracy",
}


def commands() -> dict[str, Command[Any] | dict[str, Command[Any]]]:
    """The commands: name -> its spec and handler, or a group of them."""
    from hybridnav.cli import barn, bench, detect, experiments, info, mapping, ros, run, soak, train

    return {
        "demo": Command(run.DemoCmd, run.run_demo),
        "bench": bench.COMMANDS,
        "plan": Command(run.PlanCmd, run.run_plan),
        "evaluate": Command(run.EvaluateCmd, run.run_evaluate),
        "train": Command(train.TrainCmd, train.run_train),
        "detect": detect.COMMANDS,
        "benchmark": Command(experiments.BenchmarkCmd, experiments.run_benchmark),
        "experiment": experiments.COMMANDS,
        "barn": barn.COMMANDS,
        "ros": ros.ROS1,
        "ros2": ros.ROS2,
        "soak": soak.COMMAND,
        "sweep": Command(train.SweepCmd, train.run_sweep),
        "record": Command(run.RecordCmd, run.run_record),
        "teleop": Command(run.TeleopCmd, run.run_teleop),
        "slam": mapping.SLAM,
        "explore": Command(mapping.ExploreCmd, mapping.run_explore),
        "maps": Command(info.MapsCmd, info.run_maps),
        "robots": Command(info.RobotsCmd, info.run_robots),
    }


def _epilog(path: str) -> str | None:
    """What a command's flags cannot say: the methods, the nodes' parameters."""
    from hybridnav.navigation.factory import methods_help

    if path in ("evaluate", "demo", "benchmark", "experiment target-error"):
        return "methods: " + methods_help()
    if path in ("ros navigate", "ros2 navigate"):
        from hybridnav.node.params import param_help

        if path == "ros2 navigate":
            from hybridnav.ros2.nav2 import Nav2Params

            return param_help(Nav2Params, 2)
        from hybridnav.ros1.move_base import MoveBaseParams

        return param_help(MoveBaseParams, 1)
    if path in ("ros slam", "ros2 slam"):
        from hybridnav.node.params import param_help
        from hybridnav.node.slam import SlamNodeParams

        return param_help(SlamNodeParams, 2 if path == "ros2 slam" else 1)
    if path == "ros sim":
        return "ROS parameters of the same names (_beams:=360, ...) override the flags; _publish_goal [True]"
    return None


def _add_command(sub: Any, name: str, path: str, command: Command[Any]) -> None:
    from hybridnav.cli.flags import add_flags

    cls = command.spec

    doc = inspect.cleandoc(cls.__doc__ or "")
    p = sub.add_parser(
        name,
        help=doc.split("\n\n")[0].replace("\n", " ").replace("%", "%%"),
        description=doc,
        epilog=_epilog(path),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_flags(p, cls)
    p.set_defaults(command_entry=command)


def build_parser() -> argparse.ArgumentParser:
    """The ``hybridnav`` parser, generated from the commands' specs."""
    p = argparse.ArgumentParser(
        prog="hybridnav",
        description=(
            "hybridnav: indoor mobile-robot navigation to a target object with a 2D LiDAR and a camera. "
            "A fast vectorized simulator (the paper's maps 1-3 and real ROS maps) with Gymnasium environments "
            "hybridnav/Map1-v0, Map2-v0, Map3-v0 and Nav-v0."
        ),
        epilog="Examples: hybridnav demo | hybridnav maps --png out/ | hybridnav bench sim --json",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, entry in commands().items():
        if isinstance(entry, dict):
            g = sub.add_parser(name, help=GROUPS[name], description=GROUPS[name])
            gsub = g.add_subparsers(dest="subcommand", metavar="WHAT", required=True)
            for sname, command in entry.items():
                _add_command(gsub, sname, f"{name} {sname}", command)
        else:
            _add_command(sub, name, name, entry)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line into the command's spec and run its handler; an input
    error is one line on stderr (exit 2), a bug one line and a logged traceback (exit 1)."""
    parser = build_parser()
    ns, extra = parser.parse_known_args(argv)
    command = " ".join(c for c in (getattr(ns, "command", None), getattr(ns, "subcommand", None)) if c)
    if extra and getattr(ns, "command", None) != "ros":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    ns.ros_args = extra  # ROS remappings and private parameters (name:=value, _param:=value)
    logging.basicConfig(level=logging.DEBUG if ns.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("jax._src.xla_bridge").setLevel(logging.WARNING)  # "no TPU" notices on every CPU machine
    if not command:
        parser.print_help()
        return 0
    from hybridnav.cli.flags import spec_from
    from hybridnav.cli.shared import with_backend
    from hybridnav.errors import HybridnavError
    from hybridnav.threads import single_blas_thread, single_thread_xla

    single_blas_thread()
    if command in ("train", "experiment beams", "bench train"):
        single_thread_xla()
    try:
        todo: Command[Any] = ns.command_entry
        spec = spec_from(ns, todo.spec)
        _check_outputs(spec)
        rc: int = with_backend(spec, lambda: int(todo.run(spec)))
    except KeyboardInterrupt:
        print(f"hybridnav {command}: interrupted", file=sys.stderr)
        return 130
    except (HybridnavError, ValueError, OSError) as e:  # ConfigError, PolicyError, bad files, outputs: say what
        if ns.verbose:
            raise
        print(f"hybridnav {command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug: a short message, and the traceback where it can be read and reported
        if ns.verbose:
            raise
        where = _log_traceback(command)
        print(
            f"hybridnav {command}: error: unexpected {type(e).__name__}: {_one_line(e)} (a bug in hybridnav; "
            f"the traceback is in {where}; run with -v to see it here)",
            file=sys.stderr,
        )
        return 1
    return rc


#: arguments that name a file or folder a command writes (checked before any work)
OUTPUT_ARGS = ("out", "json", "png", "mcap")


def _check_outputs(spec: Any) -> None:
    """Every output named on the command line must be writable before the work that fills it starts."""
    from hybridnav.io import check_writable

    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if f.name in OUTPUT_ARGS and isinstance(value, str) and value:
            check_writable(value, f"--{f.name}")


def _one_line(e: BaseException) -> str:
    """An exception's message on one line (``OSError``s as 'what: file')."""
    if isinstance(e, OSError) and e.strerror and e.filename is not None and not str(e).startswith(str(e.filename)):
        text = f"{e.filename}: {e.strerror}"
    else:
        text = str(e) or type(e).__name__
    return " ".join(text.split())


def _log_traceback(command: str) -> str:
    """Write the current exception's traceback to a log file (``$HYBRIDNAV_LOG_DIR``, else the user cache
    folder, else the temporary folder); returns its path."""
    import os
    import tempfile
    import time
    import traceback

    text = f"hybridnav {' '.join(sys.argv[1:]) or command}\n{traceback.format_exc()}"
    name = f"crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    homes = [os.environ.get("HYBRIDNAV_LOG_DIR"), os.path.join(os.path.expanduser("~"), ".cache", "hybridnav")]
    for folder in [h for h in homes if h] + [tempfile.gettempdir()]:
        try:
            return str(atomic_write_text(pathlib.Path(folder) / name, text))
        except OSError:
            continue
    return "(nowhere: no writable log folder)"


if __name__ == "__main__":
    sys.exit(main())
