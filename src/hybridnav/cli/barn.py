"""BARN: hybridnav on the field's public navigation benchmark, by the challenge's protocol and score."""

from __future__ import annotations

import pathlib
import sys
from typing import Any, Literal

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import (
    BackendFlag,
    Command,
    Count,
    Seed,
    Seeded,
    Workers,
    backend_of,
    flag_needs,
    frozen,
    needing,
)
from hybridnav.config import ConfigError, NonNegative
from hybridnav.extras import need


@frozen
class BarnRunCmd(Seeded, Workers, BackendFlag):
    """Run a method on BARN's worlds by the challenge's protocol (start, goal 10 m ahead, 1 m radius, 100 s from
    0.1 m moved, any contact a collision) and score (success x OT / clip(AT, 2 OT, 8 OT)), the Jackal mapless:
    barn.json (summary and every run), barn.csv, barn.md, score_by_world.png and hardest.png. docs/barn.md explains
    the protocol and reports the figures."""

    #: the BARN worlds: the .tar.xz as shipped, or a folder holding worlds/ and paths/
    worlds: str | None = arg(None, metavar="PATH")
    #: the navigator: navigation (the classical navigator tuned for the Jackal), movebase_dwa (the challenge's
    #: baseline parameters), policy (the learned BARN policy alone) or hybrid (the policy while the goal is in the
    #: LiDAR's line of sight, navigation otherwise)
    method: Literal["navigation", "movebase_dwa", "policy", "hybrid"] = "navigation"
    #: policy and hybrid: the BARN policy file (`hybridnav barn train`); default: the shipped one
    policy: str | None = arg(None, metavar="FILE")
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


def _worlds_path(worlds: str | None, command: str) -> str:
    if worlds is None:
        raise ConfigError(
            f"barn {command} needs --worlds PATH: the BARN .tar.xz as shipped, or a folder with worlds/, paths/"
        )
    return worlds


def run_barn(spec: BarnRunCmd) -> int:
    from hybridnav.experiments.barn.report import barn_table, write_barn_outputs
    from hybridnav.experiments.barn.run import BarnSpec, barn_run
    from hybridnav.experiments.barn.worlds import load_worlds, parse_selection

    source = _worlds_path(spec.worlds, "run")
    selection = parse_selection(spec.select)
    worlds = load_worlds(source, selection)
    run = BarnSpec(
        spec.method, spec.runs, spec.seed, spec.odometry_slip, spec.workers, backend_of(spec), policy=spec.policy
    )
    summary, records = barn_run(spec.method, worlds, run, source=(str(pathlib.Path(source).resolve()), selection))
    path = write_barn_outputs(spec.out, summary, records, worlds)
    sys.stdout.write(barn_table([summary]) + f"wrote {path} and its CSV, table and plots\n")
    return 0


@frozen
class BarnTrainCmd(Seeded, Workers):
    """Train the BARN policy (the paper's [target, LiDAR] policy with the goal in place of the target column) by
    DAgger with the classical navigator as the expert, on the worlds other than the 50 test worlds:
    barn_policy.npz (the best iteration's), barn_dagger.npz (the checkpoint; --resume continues from it),
    training.json / .md / .png."""

    #: the BARN worlds: the .tar.xz as shipped, or a folder holding worlds/ and paths/
    worlds: str | None = arg(None, metavar="PATH")
    #: DAgger iterations (0: the expert drives; later: the policy, the expert in a share beta**it of the runs)
    iterations: Count = 8
    #: runs per iteration, on training worlds drawn without replacement
    runs_per_iteration: Count = 200
    #: gradient steps fitting the actor after each iteration
    updates: Count = 5000
    #: the output folder
    out: str = "results/barn/train"
    #: continue the run in --out from its checkpoint
    resume: bool = False
    seed: Seed = 0


def train_barn(spec: BarnTrainCmd) -> int:
    from hybridnav.experiments.barn.protocol import TEST_WORLDS
    from hybridnav.experiments.barn.training import BarnTrainSpec, barn_dagger
    from hybridnav.experiments.barn.worlds import load_worlds

    source = str(pathlib.Path(_worlds_path(spec.worlds, "train")).resolve())
    train = [w.index for w in load_worlds(source, None) if w.index not in TEST_WORLDS]
    cfg = BarnTrainSpec(iterations=spec.iterations, runs_per_iteration=spec.runs_per_iteration, updates=spec.updates,
                        seed=spec.seed, workers=spec.workers)  # fmt: skip
    record = barn_dagger(source, train, cfg, pathlib.Path(spec.out), resume=spec.resume)
    sys.stdout.write(
        f"trained on {len(train)} worlds; kept the fit after iteration {record['kept_iteration']}: "
        f"{pathlib.Path(spec.out) / 'barn_policy.npz'}\n"
    )
    return 0


COMMANDS: dict[str, Command[Any]] = {
    "run": Command(BarnRunCmd, run_barn, flag_needs),
    "train": Command(BarnTrainCmd, train_barn, needing(need("learn"))),
}
