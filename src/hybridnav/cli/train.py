"""Training a policy and sweeping its hyperparameters."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import Command, OneMap, Output, RayAddress, RobotFlag, Seed, Seeded, frozen, needing
from hybridnav.config import Range, load_config
from hybridnav.extras import need
from hybridnav.learning.config import COMMAND_LINE_FIELDS, TrainConfig


@frozen
class TrainCmd(Seeded, OneMap, RobotFlag):
    """Train a policy: SAC, SAC from behavior cloning, BC alone, DAgger or PPO. The flags are TrainConfig's fields
    (docs/learning.md); they override --config, and the ones not given keep TrainConfig's defaults."""

    defaults_from: ClassVar[type] = TrainConfig

    map: str | None = None  # type: ignore[assignment]
    beams: Annotated[int, Range(1, 10_000)] | None = None
    method: Literal["sac", "sac_bc", "bc", "dagger", "ppo"] | None = None
    steps: Annotated[int, Range(0, 10**11)] | None = None
    seed: Seed | None = None  # type: ignore[assignment]
    n_envs: Annotated[int, Range(1, 4096)] | None = None
    demos: str | None = None
    robust: bool | None = None
    #: YAML of TrainConfig fields (the flags override it)
    config: str | None = None
    #: output folder (policy.npz, best_policy.npz, checkpoint.json and its parts, train.json)
    out: str = "runs/train"
    #: continue from the (verified) checkpoint in --out
    resume: bool = arg(False, exclusive="once")
    #: start again in an --out that holds a training checkpoint
    overwrite: bool = arg(False, exclusive="once")

    def train_config(self) -> TrainConfig:
        """``--config``'s TrainConfig with the flags given (:data:`~hybridnav.learning.config.COMMAND_LINE_FIELDS`,
        the one list of them) over it."""
        flags = {name: getattr(self, name) for name in COMMAND_LINE_FIELDS}
        return load_config(TrainConfig, self.config, flags, "training config")


@frozen
class SweepCmd(RayAddress, Output):
    """A hyperparameter search over TrainConfig fields with Ray Tune (ASHA)."""

    #: the sweep YAML (base, space, trials, minutes, metric, ...)
    config: str = arg()
    out: str = "runs/sweep"


def run_train(spec: TrainCmd) -> int:
    from hybridnav.learning.train import train

    cfg = spec.train_config()
    summary = train(cfg, spec.out, resume=spec.resume, overwrite=spec.overwrite)
    ev = summary["final_eval"]
    print(
        f"trained {cfg.method} on {cfg.map} ({cfg.beams} beams{', robot ' + cfg.robot if cfg.robot else ''}) for "
        f"{summary['env_steps']} env steps in "
        f"{summary['wall_s'] / 60:.1f} min: deterministic success {ev['success_rate']:.2f}, reward "
        f"{ev['mean_reward']:.1f}; wrote {spec.out}/policy.npz"
    )
    return 0


def run_sweep(spec: SweepCmd) -> int:
    from hybridnav.learning.sweep import load_sweep
    from hybridnav.learning.sweep import run_sweep as sweep_trials

    summary = sweep_trials(load_sweep(spec.config), spec.out, address=spec.ray_address)
    best = summary["best"]
    if not summary["complete"]:
        left = sum(1 for t in summary["trials"] if t[summary["metric"]] is None or t["error"])
        print(f"sweep: interrupted with {left} trial(s) unfinished; run the same command again to resume them")
    print(
        f"sweep: {len(summary['trials'])} trials; best {summary['metric']} {best[summary['metric']]:.3f} with "
        f"{best['config']}; wrote {spec.out}/best_config.yaml, best_policy.npz, results.md, results.json, results.png"
    )
    return 0


TRAIN = Command(TrainCmd, run_train, needing(need("learn")))
SWEEP = Command(SweepCmd, run_sweep, needing(need("learn"), need("ray")))
