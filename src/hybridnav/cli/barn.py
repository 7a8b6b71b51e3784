"""BARN: hybridnav on the field's public navigation benchmark, by the challenge's protocol and score."""

from __future__ import annotations

import pathlib
import sys
from typing import Literal

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import BackendFlag, Command, Count, Seed, Seeded, Workers, backend_of, frozen
from hybridnav.config import ConfigError, NonNegative


@frozen
class BarnRunCmd(Seeded, Workers, BackendFlag):
    """Run a method on BARN's worlds by the challenge's protocol (start, goal 10 m ahead, 1 m radius, 100 s from
    0.1 m moved, any contact a collision) and score (success x OT / clip(AT, 2 OT, 8 OT)), the Jackal mapless:
    barn.json (summary and every run), barn.csv, barn.md, score_by_world.png and hardest.png. docs/barn.md explains
    the protocol and reports the figures."""

    #: the BARN worlds: the .tar.xz as shipped, or a folder holding worlds/ and paths/
    worlds: str | None = arg(None, metavar="PATH")
    #: the navigator: navigation (the classical navigator tuned for the Jackal) or movebase_dwa (the challenge's
    #: baseline parameters)
    method: Literal["navigation", "movebase_dwa"] = "navigation"
    #: the worlds: all, test (0, 6, ..., 294), a list (0,6,12), a range (0-49) or a slice (0:300:6)
    select: str = "test"
    #: runs per world (they differ by their seed: LiDAR noise and odometry slip)
    runs: Count = 1
    #: the odometry's slip: the fractional std of v and w per control step
    odometry_slip: NonNegative = 0.02
    #: the output folder
    out: str = "results/barn"
    #: the seed; run r of world N draws its LiDAR noise and odometry slip from (seed, N, r), the same on any backend
    seed: Seed = 0


def run_barn(spec: BarnRunCmd) -> int:
    from hybridnav.experiments.barn.report import barn_table, write_barn_outputs
    from hybridnav.experiments.barn.run import BarnSpec, barn_run
    from hybridnav.experiments.barn.worlds import load_worlds, parse_selection

    if spec.worlds is None:
        raise ConfigError("barn run needs --worlds PATH: the BARN .tar.xz as shipped, or a folder with worlds/, paths/")
    selection = parse_selection(spec.select)
    worlds = load_worlds(spec.worlds, selection)
    run = BarnSpec(spec.method, spec.runs, spec.seed, spec.odometry_slip, spec.workers, backend_of(spec))
    summary, records = barn_run(spec.method, worlds, run, source=(str(pathlib.Path(spec.worlds).resolve()), selection))
    path = write_barn_outputs(spec.out, summary, records, worlds)
    sys.stdout.write(barn_table([summary]) + f"wrote {path} and its CSV, table and plots\n")
    return 0


COMMANDS = {"run": Command(BarnRunCmd, run_barn)}
