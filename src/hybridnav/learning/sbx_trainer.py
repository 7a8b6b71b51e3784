"""SBX's SAC, SAC+BC (:mod:`hybridnav.learning.sacbc`), BC alone and PPO as a
:class:`~hybridnav.learning.loop.Trainer`: each advance runs SBX's ``learn`` on to the loop's next event."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from hybridnav.learning.checkpoint import Checkpoint
from hybridnav.learning.config import TrainConfig, ent_coef_of, env_config, parse_ent_coef
from hybridnav.learning.demos import Demonstrations
from hybridnav.learning.loop import Advance, Part
from hybridnav.policy import NumpyPolicy, from_sbx_params, from_sbx_ppo_params


def sb3_logger(tensorboard: pathlib.Path | None) -> Any:
    """SB3's logger writing TensorBoard events to ``tensorboard``, or nothing (None). SB3's own default (``configure``
    without a folder) leaves an empty ``SB3-<date>`` folder in the system's temporary folder on every ``learn``."""
    from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat

    if tensorboard is None:
        return Logger(None, [])
    tensorboard.mkdir(parents=True, exist_ok=True)
    return Logger(str(tensorboard), [TensorBoardOutputFormat(str(tensorboard))])


def sbx_sac_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    """SBX ``SAC`` arguments from ``cfg`` common to ``train`` and ``hybridnav bench train``'s plain-SBX baseline."""
    return {
        "buffer_size": cfg.buffer_size,
        "batch_size": cfg.batch_size,
        "gamma": cfg.gamma,
        "tau": cfg.tau,
        "learning_starts": cfg.learning_starts,
        "gradient_steps": cfg.gradient_steps,
        "target_entropy": cfg.target_entropy,
        "seed": cfg.seed,
        "policy_kwargs": {"net_arch": list(cfg.net_arch)},
        "verbose": 0,
    }


class StepClock:
    """The env steps a model has taken, as its learning-rate schedule reads them (updated by the collector)."""

    def __init__(self) -> None:
        self.steps = 0


class ActorWarmup:
    """A learning-rate schedule: 0 (the actor keeps its behavior-cloned weights) until ``warmup`` env steps, then
    ``lr``. It reads the step count from ``clock``, so it holds across the loop's ``learn`` calls."""

    def __init__(self, lr: float, warmup: int, clock: StepClock) -> None:
        self.lr, self.warmup, self.clock = lr, warmup, clock

    def __call__(self, _progress_remaining: float) -> float:
        return 0.0 if self.clock.steps < self.warmup else self.lr


def _collector(trainer: SBXTrainer) -> Any:
    """An SB3 callback that gathers the episodes that end for the loop and stops ``learn`` when time is up."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Collector(BaseCallback):  # type: ignore[misc]
        def _on_step(self) -> bool:
            trainer.clock.steps = int(self.num_timesteps)
            rewards = self.locals["rewards"]
            trainer.acc += rewards
            for i, d in enumerate(self.locals["dones"]):
                if d:
                    trainer.pending.returns.append(float(trainer.acc[i]))
                    trainer.pending.successes.append(bool(self.locals["infos"][i].get("is_success", False)))
                    trainer.acc[i] = 0.0
            return not trainer.stop()

    return Collector()


class SBXTrainer:
    """SBX's algorithms behind the loop. ``demos``: the demonstrations of sac_bc and bc."""

    per_advance = False

    def __init__(self, cfg: TrainConfig, out: pathlib.Path, demos: Demonstrations | None = None) -> None:
        from sbx import PPO, SAC

        from hybridnav.envs.sb3 import SB3VecEnv
        from hybridnav.learning.sacbc import sac_with_bc

        self.cfg, self.out, self.demos = cfg, out, demos
        self.kind = f"sbx-{cfg.method}"
        self.env_config = env_config(cfg)
        self.venv = SB3VecEnv(cfg.n_envs, self.env_config)
        self.venv.seed(cfg.seed)
        self.cls: Any = SAC
        if cfg.method == "ppo":
            self.cls = PPO
        elif cfg.method == "sac_bc" and cfg.bc_weight > 0 and demos is not None:
            self.cls = sac_with_bc(demos, cfg.bc_weight, cfg.bc_decay_updates, cfg.batch_size)
        self.clock = StepClock()
        self.acc = np.zeros(cfg.n_envs)
        self.pending = Advance()
        self.stop: Any = lambda: False
        self.model: Any = None
        self.collector: Any = None

    @property
    def steps(self) -> int:
        return int(self.model.num_timesteps)

    @property
    def planned(self) -> int:
        return 0 if self.cfg.method == "bc" else self.cfg.steps

    @property
    def updates(self) -> int:
        return int(getattr(self.model, "_n_updates", 0))

    def meta(self) -> dict[str, Any]:
        return {}

    def _learning_rate(self) -> Any:
        cfg = self.cfg
        if cfg.method == "sac_bc" and cfg.critic_warmup_steps > 0:
            return ActorWarmup(cfg.learning_rate, cfg.critic_warmup_steps, self.clock)
        return cfg.learning_rate

    def _with_logger(self) -> None:
        """SB3's own figures (losses, temperature) as TensorBoard events in ``tb/<method>_sbx``, set once for every
        ``learn`` call the loop makes."""
        tb = self.out / "tb" / f"{self.cfg.method}_sbx" if self.cfg.tensorboard else None
        self.model.set_logger(sb3_logger(tb))

    def start(self, meta: dict[str, Any], say: Any) -> None:
        from dataclasses import asdict

        from hybridnav.learning.bc import behavior_clone
        from hybridnav.learning.sacbc import seed_replay_buffer

        cfg = self.cfg
        if cfg.method == "ppo":
            self.model = self.cls(
                "MlpPolicy",
                self.venv,
                learning_rate=cfg.learning_rate,
                n_steps=cfg.ppo_n_steps,
                batch_size=cfg.ppo_batch_size,
                n_epochs=cfg.ppo_epochs,
                gamma=cfg.gamma,
                seed=cfg.seed,
                policy_kwargs={"net_arch": list(cfg.net_arch)},
                verbose=0,
            )
        else:
            self.model = self.cls(
                "MlpPolicy",
                self.venv,
                learning_rate=self._learning_rate(),
                qf_learning_rate=cfg.learning_rate,
                ent_coef=parse_ent_coef(ent_coef_of(cfg)),
                **sbx_sac_kwargs(cfg),
            )
            if self.demos is not None:
                demos = self.demos
                bc = behavior_clone(
                    self.model, demos, iterations=cfg.bc_iterations, rng=np.random.default_rng(cfg.seed)
                )
                meta["bc"] = asdict(bc) | {"pairs": int(len(demos.obs))}
                if cfg.method == "sac_bc" and cfg.demo_replay:
                    meta["demo_transitions_in_buffer"] = seed_replay_buffer(self.model, demos)
                say(f"BC on {len(demos.obs)} pairs: held-out MSE {bc.initial_val_mse:.3f} -> {bc.val_mse:.4f}")
        self._with_logger()

    def restore(self, ck: Checkpoint) -> str:
        custom = {"learning_rate": self._learning_rate()} if self.cfg.method != "ppo" else {}
        self.model = self.cls.load(ck.parts["model"], env=self.venv, custom_objects=custom)
        if "buffer" in ck.parts:
            self.model.load_replay_buffer(ck.parts["buffer"])
        self.clock.steps = self.steps
        self._with_logger()
        rows = self.model.replay_buffer.size() * self.model.n_envs if "buffer" in ck.parts else 0
        held = f", {rows} transitions in the replay buffer" if "buffer" in ck.parts else ""
        return f"{self.steps} env steps{held}"

    def finished(self) -> bool:
        return self.steps >= self.planned

    def advance(self, until: int, stop: Any) -> Advance:
        self.stop, self.pending = stop, Advance()
        if self.collector is None:
            self.collector = _collector(self)
        self.model.learn(
            total_timesteps=max(1, until - self.steps),
            callback=self.collector,
            reset_num_timesteps=False,
            log_interval=20,
        )
        return self.pending

    def figures(self) -> dict[str, Any]:
        return {}

    def policy(self, meta: dict[str, Any]) -> NumpyPolicy:
        convert = from_sbx_ppo_params if self.cfg.method == "ppo" else from_sbx_params
        return convert(self.model.policy.actor_state.params, meta)

    def parts(self) -> dict[str, Part]:
        parts: dict[str, Part] = {"model": (".zip", self.model.save)}
        if self.cfg.method != "ppo":
            parts["buffer"] = (".pkl", self.model.save_replay_buffer)
        return parts

    def close(self) -> None:
        """Nothing to release (SB3's logger closes with the process)."""
