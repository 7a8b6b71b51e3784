"""The paper's experiments: Table 1, the target position's error, the tanh slope, the LiDAR beams."""

from __future__ import annotations

import pathlib
from typing import TYPE_CHECKING, Annotated, Any, Literal

from hybridnav.cli.flags import arg
from hybridnav.cli.run import PolicyFlags, methods_epilog
from hybridnav.cli.shared import (
    BackendFlag,
    Command,
    ConditionKnobs,
    ConditionsFlag,
    Count,
    DetectorFlag,
    Episodes,
    LockstepFlag,
    ManyMaps,
    OneMap,
    Output,
    Periods,
    PolicyRobot,
    Seed,
    Workers,
    backend_of,
    flag_needs,
    frozen,
)
from hybridnav.config import NonNegative, Range, load_config
from hybridnav.extras import Need, need
from hybridnav.learning.config import TrainConfig

if TYPE_CHECKING:
    from hybridnav.conditions import Conditions


@frozen
class ExperimentConditions(DetectorFlag, ConditionsFlag):
    def experiment_conditions(self) -> tuple[Conditions, str]:
        """The experiment's base conditions (``--conditions``, ``--map-source``) and detector (``--detector``, else
        the conditions', else threshold); the conditions record the detector where they name one."""
        from dataclasses import replace

        cond = self.run_conditions()
        if self.detector is not None and cond.detector is not None:
            cond = replace(cond, detector=self.detector)
        return cond, self.detector or cond.detector or "threshold"


@frozen
class BenchmarkCmd(Episodes, Workers, ManyMaps, ConditionKnobs, BackendFlag, LockstepFlag, PolicyRobot, Output):
    """The paper's Table 1: every method on every map, the same seeded episodes."""

    #: the methods (default: Table 1's five and dagger)
    methods: tuple[str, ...] = ("sac", "navigation", "sac_bc", "bc", "hybrid", "dagger")
    episodes: Count = 200
    #: target detector(s) (threshold, onnx, onnx:PATH, exact): the first for every method; each further one adds a
    #: `hybrid [name]` column, e.g. --detector threshold onnx
    detector: tuple[str, ...] | None = None
    out: str = "results/table1"


@frozen
class BeamsCmd(ManyMaps, BackendFlag, Output):
    """Reward curves for each map x beams x method x seed (PNG + CSV)."""

    #: LiDAR beam counts
    beams: tuple[Annotated[int, Range(1, 10_000)], ...] = (24, 50, 100)
    #: the methods
    methods: tuple[Literal["sac", "sac_bc"], ...] = ("sac", "sac_bc")
    #: training seeds
    seeds: tuple[Seed, ...] = (0, 1, 2)
    #: env steps per run (default: TrainConfig's)
    steps: Count | None = None
    #: robots in each run's vector env (default: TrainConfig's)
    n_envs: Annotated[int, Range(1, 4096)] | None = None
    #: YAML of TrainConfig fields shared by every run
    config: str | None = None
    out: str = "runs/experiment_beams"


@frozen
class TargetErrorCmd(Episodes, Workers, ManyMaps, ExperimentConditions, BackendFlag, LockstepFlag, Output):
    """Success and reward of navigation, hybrid and sac_bc against the target position's error."""

    maps: tuple[str, ...] = ("map2", "map3")
    #: the target errors: sigma per axis (m)
    errors: tuple[NonNegative, ...] = (0.0, 0.1, 0.2, 0.3, 0.5)
    #: the methods
    methods: tuple[str, ...] = ("navigation", "hybrid", "sac_bc")
    episodes: Count = 100
    out: str = "results/target_error"


@frozen
class SlopeCmd(Episodes, Workers, OneMap, PolicyFlags, ExperimentConditions, BackendFlag, LockstepFlag, Output):
    """The paper's tanh slope factor against oscillation, with and without latency."""

    map: str = "map1"
    #: the learned method
    method: Literal["sac", "sac_bc", "bc"] = "sac_bc"
    #: slope factors in (0, 1]
    slopes: tuple[Annotated[float, Range(0.0, 1.0, lo_open=True)], ...] = (1.0, 0.75, 0.5, 0.25)
    #: the latency case in control periods, sensing and acting (0 0: none)
    latency: tuple[Periods, Periods] = arg((2, 1), metavar=("SENSE", "ACT"))
    episodes: Count = 100
    out: str = "results/slope"


def run_benchmark(spec: BenchmarkCmd) -> int:
    from hybridnav.experiments.table1 import benchmark

    benchmark(
        spec.out,
        spec.maps,
        spec.methods,
        spec.episodes,
        seed=spec.seed,
        workers=spec.workers,
        detectors=spec.detector,
        max_steps=spec.max_steps,
        conditions=spec.run_conditions(),
        robot=spec.robot,
        any_robot=spec.any_robot,
        backend=backend_of(spec),
    )
    print((pathlib.Path(spec.out) / "table1.md").read_text(), end="")
    print(f"wrote {spec.out}/table1.md, results.json, results.csv, bars.png, trajectories_<map>.png")
    return 0


def run_beams(spec: BeamsCmd) -> int:
    from hybridnav.experiments.beams import beams_experiment

    base = load_config(TrainConfig, spec.config, {"steps": spec.steps, "n_envs": spec.n_envs}, "training config")
    grid = (list(spec.maps), list(spec.beams), list(spec.methods), list(spec.seeds))
    res = beams_experiment(spec.out, *grid, base, backend=backend_of(spec))
    print((pathlib.Path(spec.out) / "summary.md").read_text(), end="")
    print(f"wrote {spec.out}/curves.csv, summary.md, summary.json and {len(res['maps'])} maps' PNGs")
    return 0


def run_target_error(spec: TargetErrorCmd) -> int:
    from hybridnav.experiments.target_error import target_error_experiment

    cond, detector = spec.experiment_conditions()
    target_error_experiment(
        spec.out,
        list(spec.maps),
        list(spec.errors),
        list(spec.methods),
        spec.episodes,
        seed=spec.seed,
        workers=spec.workers,
        detector=detector,
        conditions=cond,
        backend=backend_of(spec),
    )
    print((pathlib.Path(spec.out) / "summary.md").read_text(), end="")
    print(f"wrote {spec.out}/results.csv, results.json, summary.md and one PNG per map")
    return 0


def run_slope(spec: SlopeCmd) -> int:
    from hybridnav.experiments.slope import slope_experiment

    cond, detector = spec.experiment_conditions()
    slope_experiment(
        spec.out,
        spec.map,
        list(spec.slopes),
        spec.latency,
        spec.method,
        spec.episodes,
        seed=spec.seed,
        workers=spec.workers,
        detector=detector,
        policy=spec.policy,
        conditions=cond,
        backend=backend_of(spec),
    )
    print((pathlib.Path(spec.out) / "summary.md").read_text(), end="")
    print(f"wrote {spec.out}/results.csv, results.json, summary.md, trajectories*.png, oscillation.png")
    return 0


#: ``hybridnav experiment WHAT``
COMMANDS: dict[str, Command[Any]] = {
    "beams": Command(BeamsCmd, run_beams, lambda spec: [*flag_needs(spec), need("learn")]),
    "target-error": Command(TargetErrorCmd, run_target_error, flag_needs, methods_epilog),
    "slope": Command(SlopeCmd, run_slope, flag_needs),
}


def benchmark_needs(spec: BenchmarkCmd) -> list[Need]:
    """The shared flags' extras, and onnxruntime where one of ``--detector`` is an ONNX model."""
    needs = flag_needs(spec)
    if any(d.startswith("onnx") for d in spec.detector or ()):
        needs.append(need("detect", "onnxruntime"))
    return needs


BENCHMARK = Command(BenchmarkCmd, run_benchmark, benchmark_needs, methods_epilog)
