"""``hybridnav train``: one command for every method. It picks the trainer (:class:`~hybridnav.learning.fastsac.
FastSAC`, :class:`~hybridnav.learning.sbx_trainer.SBXTrainer`, :class:`~hybridnav.learning.dagger.DAgger`), gets
the demonstrations the method needs, and runs the one loop (:mod:`hybridnav.learning.loop`); the final
``policy.npz`` is the deployable numpy actor."""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from typing import Any

import numpy as np

from hybridnav.learning.config import TrainConfig, env_config
from hybridnav.learning.demos import Demonstrations
from hybridnav.learning.loop import Trainer, TrainingRun, standard_callbacks


def train(
    cfg: TrainConfig,
    out: str | pathlib.Path,
    resume: bool = False,
    progress: bool = True,
    overwrite: bool = False,
    on_eval: Callable[[int, dict[str, float]], None] | None = None,
) -> dict[str, Any]:
    """Train ``cfg`` into ``out`` and return the run record (``train.json``'s content).

    ``out`` is locked for the run (a second run into it refuses at once). ``resume`` continues from the verified
    checkpoint (its history and replay buffer included) and refuses clearly when there is none or it does not
    match its manifest; without it, a folder that holds a checkpoint is refused unless ``overwrite``.
    ``on_eval(env_steps, evaluation)`` is called after each periodic deterministic evaluation (a sweep's
    scheduler reads it)."""
    from hybridnav.io import locked_folder
    from hybridnav.learning.checkpoint import prepare_output
    from hybridnav.threads import single_blas_thread, single_thread_xla

    single_blas_thread()
    single_thread_xla()  # effective when nothing has started JAX yet (the command line)
    out = pathlib.Path(out)
    with locked_folder(out, "hybridnav train"):
        prepare_output(out, resume, overwrite)
        out.mkdir(parents=True, exist_ok=True)
        trainer = make_trainer(cfg, out, resume)
        return TrainingRun(cfg, out, trainer, standard_callbacks(cfg, on_eval), progress).fit(resume)


def make_trainer(cfg: TrainConfig, out: pathlib.Path, resume: bool) -> Trainer:
    """The trainer of ``cfg.method`` (and ``cfg.trainer``), with the demonstrations it needs."""
    if cfg.method == "dagger":
        from hybridnav.learning.dagger import DAgger

        return DAgger(cfg)
    demos = training_demos(cfg, out, resume) if cfg.method in ("sac_bc", "bc") else None
    if cfg.trainer == "fast" and cfg.method in ("sac", "sac_bc"):
        from hybridnav.learning.fastsac import FastSAC

        return FastSAC(cfg, demos)
    from hybridnav.learning.sbx_trainer import SBXTrainer

    return SBXTrainer(cfg, out, demos)


def training_demos(cfg: TrainConfig, out: pathlib.Path, resume: bool) -> Demonstrations:
    """sac_bc's and bc's demonstrations, kept as ``out/demos.npz``: those a resumed run used, else ``cfg.demos``
    (checked against the env's observation size), else ``demo_episodes`` of the target seeker."""
    from hybridnav.envs.nav import NavEnv
    from hybridnav.learning.demos import record_seeker

    path = out / "demos.npz"
    if resume and path.exists():
        return Demonstrations.load(path)
    env_cfg = env_config(cfg)
    if cfg.demos:
        demos = Demonstrations.load(cfg.demos)
        env = NavEnv(config=env_cfg)
        want = int(np.prod(env.observation_space.shape or (0,)))
        if demos.obs.shape[1] != want:
            raise ValueError(
                f"{cfg.demos}: observations have {demos.obs.shape[1]} entries, the env {want} "
                f"(Target + {cfg.beams} beams); record them with --beams {demos.obs.shape[1] - 1} or train with it"
            )
    else:
        # the observation-only expert: its actions are a function of what the policy sees
        demos = record_seeker(NavEnv(config=env_cfg), cfg.demo_episodes, seed=10_000 + cfg.seed)
        if len(demos) == 0:
            raise ValueError(
                f"the target seeker reached the target in none of its {cfg.demo_episodes} demonstration episodes "
                f"on {cfg.map}; raise demo_episodes or task.max_steps, or pass recorded demos"
            )
    demos.save(path)
    return demos
