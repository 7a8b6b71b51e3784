"""What a training run is: :class:`TrainConfig` (every hyperparameter, with its default), the env it trains in,
and the command line that reproduces it."""

from __future__ import annotations

import json
import pathlib
from dataclasses import asdict, dataclass, field, replace
from typing import Annotated, Any, Literal

from hybridnav.conditions import TB3_ACCELERATION
from hybridnav.config import Fraction, NonNegative, Positive, Range, check_fields
from hybridnav.sim.config import DelayConfig, EnvConfig

#: the methods ``hybridnav train`` runs
METHODS = ("sac", "sac_bc", "bc", "dagger", "ppo")


@dataclass(frozen=True)
class TrainConfig:
    """A training run: the task, the method and its hyperparameters (SAC: Eqs. 7-9 of the paper, twin critics with
    targets, a learned temperature, target entropy -2). docs/learning.md says how the defaults were chosen."""

    map: str = "map1"
    #: the robot: a profile name (turtlebot3_burger, limo) or a profile YAML file (``--robot``); None: the map's
    #: robot (the TurtleBot3 Burger, with what the map's env_defaults say of it)
    robot: str | None = None
    #: LiDAR beams the policy sees
    beams: Annotated[int, Range(1, 10_000)] = 24
    #: the method: SAC, SAC from behavior cloning, BC alone, DAgger (of the memory expert) or PPO
    method: Literal["sac", "sac_bc", "bc", "dagger", "ppo"] = "sac"
    #: env steps, all envs together
    steps: Annotated[int, Range(0, 10**11)] = 100_000
    seed: int = 0
    #: robots in the vector env (each vector-env step is ``n_envs`` env steps)
    n_envs: Annotated[int, Range(1, 4096)] = 32
    #: hidden layer widths of the actor and the critics
    net_arch: tuple[Annotated[int, Range(1, 4096)], ...] = (64, 64)
    learning_rate: Positive = 3e-4
    batch_size: Annotated[int, Range(1, 10**6)] = 256
    #: replay buffer capacity in transitions
    buffer_size: Annotated[int, Range(1, 10**9)] = 300_000
    gamma: Fraction = 0.99
    #: soft target update rate
    tau: Fraction = 0.005
    #: env steps of uniformly random actions before the first update (sac)
    learning_starts: Annotated[int, Range(0, 10**11)] = 2_000
    #: gradient steps per vector-env step
    gradient_steps: Annotated[int, Range(1, 10_000)] = 8
    target_entropy: float = -2.0
    #: sac_bc / bc: episodes of the target seeker recorded as demonstrations
    demo_episodes: Annotated[int, Range(1, 100_000)] = 20
    #: sac_bc / bc: a demonstrations .npz (e.g. from ``hybridnav teleop``) instead of recording the target seeker
    demos: str | None = None
    #: behavior-cloning updates before SAC starts
    bc_iterations: Annotated[int, Range(0, 10**8)] = 500
    #: sac_bc: update only the critics for this many env steps, so an untrained critic does not undo the BC actor
    critic_warmup_steps: Annotated[int, Range(0, 10**11)] = 10_000
    #: sac_bc: weight lam of the BC term kept in the actor loss (TD3+BC style, scaled by mean|Q|); 0 = the paper's
    #: plain "BC, then SAC"
    bc_weight: NonNegative = 0.4
    #: sac_bc: lam decays linearly to 0 over this many actor updates (gradient steps)
    bc_decay_updates: Annotated[int, Range(1, 10**11)] = 40_000
    #: sac_bc: write the demonstrations' transitions into the replay buffer before training
    demo_replay: bool = True
    #: SAC's temperature: "auto" learns it from 1.0 (Eq. 9); "auto_X" from X; a number fixes it. None: "auto" for
    #: sac, "0.005" for sac_bc
    ent_coef: str | None = None
    #: a progress line and a history record every this many env steps
    log_every: Annotated[int, Range(1, 10**11)] = 5_000
    #: a deterministic evaluation (seeds 50 000 + i) every this many env steps; the best policy is kept
    eval_every: Annotated[int, Range(1, 10**11)] = 10_000
    eval_episodes: Annotated[int, Range(1, 100_000)] = 40
    #: a resumable checkpoint every this many env steps
    checkpoint_every: Annotated[int, Range(1, 10**11)] = 20_000
    #: write TensorBoard event files to ``out``/tb (losses, temperature, episode reward / success, evaluations)
    tensorboard: bool = True
    #: env settings over the map's and the robot's (the sections of :class:`hybridnav.envs.config.EnvConfig`)
    env_overrides: dict[str, Any] = field(default_factory=dict)
    #: dagger: robots in its vector env
    dagger_envs: Annotated[int, Range(1, 4096)] = 32
    #: dagger: the actor's hidden layer widths
    dagger_net_arch: tuple[Annotated[int, Range(1, 4096)], ...] = (256, 256)
    #: dagger: iterations (the first records the expert)
    dagger_iterations: Annotated[int, Range(0, 10_000)] = 10
    #: dagger: env steps per iteration
    dagger_steps: Annotated[int, Range(1, 10**10)] = 30_000
    #: dagger: the expert drives a share beta = dagger_beta ** iteration of the episodes
    dagger_beta: Fraction = 0.5
    #: dagger: Gaussian action noise (std, in normalized actions) on the expert's own steps
    dagger_noise: NonNegative = 0.1
    #: dagger: fitting updates per iteration
    dagger_updates: Annotated[int, Range(0, 10**8)] = 3_000
    dagger_batch_size: Annotated[int, Range(1, 10**6)] = 512
    dagger_learning_rate: Positive = 1e-3
    #: dagger with a randomized latency: the expert labels the observation just taken, the policy sees the late one
    dagger_live_labels: bool = True
    #: sac / sac_bc: "fast" (:mod:`hybridnav.learning.fastsac`, the same algorithm in one jitted update) or "sbx"
    #: (SBX's SAC with :mod:`hybridnav.learning.sacbc`)
    trainer: Literal["fast", "sbx"] = "fast"
    #: train under the real robot's latency, drawn per episode (sensing 0-2 periods late, one more in a fifth of
    #: them, commands 0-1 periods late) and the TurtleBot3's acceleration limits (``--robust``)
    robust: bool = False
    #: stop training after this many minutes of wall time, whatever ``steps`` says
    max_minutes: Positive | None = None
    #: ppo: rollout length per env
    ppo_n_steps: Annotated[int, Range(1, 10**6)] = 256
    #: ppo: minibatch size
    ppo_batch_size: Annotated[int, Range(1, 10**7)] = 1024
    #: ppo: epochs per rollout
    ppo_epochs: Annotated[int, Range(1, 10_000)] = 10

    def __post_init__(self) -> None:
        check_fields(self)


#: the latency ``robust`` trains under, drawn per episode
ROBUST_DELAY = DelayConfig(max_sense_steps=2, max_act_steps=1, jitter_prob=0.2)


def robust_env(env: EnvConfig) -> EnvConfig:
    """What ``robust`` makes of ``env``: :data:`ROBUST_DELAY`'s latency and the TurtleBot3's acceleration limits."""
    from hybridnav.envs.config import with_acceleration

    return with_acceleration(replace(env, delay=ROBUST_DELAY), TB3_ACCELERATION)


#: the fields the ``hybridnav train`` command line names (the others go into ``--config`` YAML)
COMMAND_LINE_FIELDS = ("map", "beams", "method", "steps", "seed", "n_envs", "demos", "robust", "robot")


def env_config(cfg: TrainConfig) -> EnvConfig:
    """The env ``cfg`` trains in (and evaluates its policies in): the map's, the robot's profile, the beams,
    ``robust``'s latency and limits, then ``cfg.env_overrides``."""
    from hybridnav.envs.config import robot_env_config, with_settings

    env = robot_env_config(cfg.map, cfg.robot, cfg.beams)
    if cfg.robust:
        env = robust_env(env)
    return with_settings(env, cfg.env_overrides, "env_overrides")


def config_changes(cfg: TrainConfig) -> dict[str, Any]:
    """The fields of ``cfg`` that differ from the defaults, other than those the command line names."""
    base = asdict(TrainConfig())
    return {k: v for k, v in asdict(cfg).items() if v != base[k] and k not in COMMAND_LINE_FIELDS}


def train_command(cfg: TrainConfig, out: str | pathlib.Path) -> str:
    """The ``hybridnav train`` command line that reproduces ``cfg`` (``--config`` YAML for the other fields)."""
    cmd = f"hybridnav train --map {cfg.map} --beams {cfg.beams} --method {cfg.method} "
    if cfg.method not in ("bc", "dagger"):
        cmd += f"--steps {cfg.steps} "
    cmd += f"--seed {cfg.seed} --out {out}"
    if cfg.n_envs != TrainConfig().n_envs:
        cmd += f" --n-envs {cfg.n_envs}"
    if cfg.demos:
        cmd += f" --demos {cfg.demos}"
    if cfg.robust:
        cmd += " --robust"
    if cfg.robot:
        cmd += f" --robot {cfg.robot}"
    changes = config_changes(cfg)
    if changes:
        cmd += " --config CONFIG.yaml  # CONFIG.yaml: " + json.dumps(changes)
    return cmd


def parse_ent_coef(text: str) -> str | float:
    """SAC's temperature setting: "auto" / "auto_X" stay strings, a number is a fixed temperature."""
    if text == "auto" or text.startswith("auto_"):
        return text
    try:
        return float(text)
    except ValueError:
        raise ValueError(f'ent_coef must be "auto", "auto_X" or a number, got {text!r}') from None


def ent_coef_of(cfg: TrainConfig) -> str:
    """``cfg.ent_coef``, or its method's default ("auto" for sac, "0.005" for sac_bc)."""
    return cfg.ent_coef or ("0.005" if cfg.method == "sac_bc" else "auto")
