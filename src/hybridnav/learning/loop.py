"""The one training loop: a :class:`Trainer` (fast SAC, SBX's SAC / SAC+BC / BC / PPO, DAgger) only advances its
algorithm; the loop and its callbacks do the rest, once for all of them: progress lines with rate and ETA, the
history, periodic deterministic evaluation that keeps the best policy, checkpoints, the time limit, resuming, and
the run record (``train.json``).

Files written into ``out``: ``policy.npz`` (the last policy), ``best_policy.npz`` and ``best.json`` (the best
evaluation so far), the checkpoint (``checkpoint.json`` and its parts, :mod:`hybridnav.learning.checkpoint`),
``train.json`` (status ``running`` at every checkpoint, ``finished`` at the end) and TensorBoard events in ``tb/``.
"""

from __future__ import annotations

import json
import pathlib
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from hybridnav.io import atomic_write_text
from hybridnav.learning.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from hybridnav.learning.config import TrainConfig, config_changes, train_command
from hybridnav.learning.evaluation import EVAL_SEED, evaluate_vector, robot_record
from hybridnav.policy import NumpyPolicy
from hybridnav.sim.config import EnvConfig

#: a checkpoint part: (file suffix, a function that writes the part to the path it is given)
Part = tuple[str, Callable[[pathlib.Path], None]]


@dataclass
class Advance:
    """What one :meth:`Trainer.advance` did: the returns and outcomes of the episodes that ended in it."""

    returns: list[float] = field(default_factory=list)
    successes: list[bool] = field(default_factory=list)


class Trainer(Protocol):
    """One algorithm, as the loop drives it."""

    #: the checkpoint's trainer name (a checkpoint of another trainer is refused on resume)
    kind: str
    #: log, evaluate and checkpoint after every advance (DAgger's iterations) instead of every N env steps
    per_advance: bool
    #: the env it trains in (also the evaluation's)
    env_config: EnvConfig

    @property
    def steps(self) -> int:
        """Env steps so far (DAgger: labelled steps)."""

    @property
    def planned(self) -> int:
        """Env steps the run will have when it is done (for the ETA)."""

    @property
    def updates(self) -> int:
        """Gradient steps so far."""

    def meta(self) -> dict[str, Any]:
        """What the run record and the policy files say of this trainer beyond the common fields."""

    def start(self, meta: dict[str, Any], say: Callable[[str], None]) -> None:
        """Set up a new run (behavior cloning, demonstrations in the buffer, ...), noting what it did in ``meta``."""

    def restore(self, ck: Checkpoint) -> str:
        """Continue from ``ck``; returns what was restored, in words."""

    def finished(self) -> bool:
        """Whether the algorithm has done all it was asked to."""

    def advance(self, until: int, stop: Callable[[], bool]) -> Advance:
        """Run the algorithm on, to at most ``until`` env steps (at least one step); ``stop()`` says the time is up."""

    def figures(self) -> dict[str, Any]:
        """Its own figures for the progress record (losses, temperature, ...)."""

    def policy(self, meta: dict[str, Any]) -> NumpyPolicy:
        """The current deterministic policy, as deployed."""

    def parts(self) -> dict[str, Part]:
        """The checkpoint's parts."""

    def close(self) -> None:
        """Release what it holds (writers, threads)."""


class Callback:
    """Called after each :meth:`Trainer.advance` (``False`` from any callback stops the run)."""

    def on_start(self, run: TrainingRun) -> None:
        """The run is about to start (or continue from a checkpoint)."""

    def on_advance(self, run: TrainingRun, adv: Advance) -> bool:
        """After an advance; returns whether to go on."""
        return True


class Periodic(Callback):
    """A callback due every ``every`` env steps, counted from where the run starts (or resumes)."""

    def __init__(self, every: int) -> None:
        self.every = every
        self.next = every

    def on_start(self, run: TrainingRun) -> None:
        self.next = run.trainer.steps + self.every

    def due(self, run: TrainingRun) -> bool:
        """Whether it fires now (after every advance for a trainer with ``per_advance``); moves it on."""
        if run.trainer.per_advance:
            return True
        if run.trainer.steps < self.next:
            return False
        self.next += self.every
        return True


class ProgressLog(Periodic):
    """Every ``every`` env steps: a history record (rates, mean return and success of the last 100 episodes, the
    trainer's figures), a progress line with the ETA, and TensorBoard scalars."""

    def __init__(self, every: int) -> None:
        super().__init__(every)
        self.returns: deque[float] = deque(maxlen=100)
        self.success: deque[float] = deque(maxlen=100)

    def on_start(self, run: TrainingRun) -> None:
        super().on_start(run)
        self.t0, self.s0, self.g0 = time.perf_counter(), run.trainer.steps, run.trainer.updates

    def on_advance(self, run: TrainingRun, adv: Advance) -> bool:
        self.returns.extend(adv.returns)
        self.success.extend(float(s) for s in adv.successes)
        n = run.trainer.steps
        if not self.due(run):
            return True
        el = max(time.perf_counter() - self.t0, 1e-9)
        sps = (n - self.s0) / el
        rec: dict[str, Any] = {
            "steps": n,
            "env_steps_per_s": sps,
            "gradient_steps_per_s": (run.trainer.updates - self.g0) / el,
            "gradient_steps": run.trainer.updates,
            "mean_reward": float(np.mean(self.returns)) if self.returns else None,
            "success_rate": float(np.mean(self.success)) if self.success else None,
            **run.trainer.figures(),
            "wall_s": time.perf_counter() - run.t_start,
        }
        run.history.append(rec)
        run.scalars("train", rec)
        eta = (run.trainer.planned - n) / max(sps, 1e-9)
        figures = "  ".join(f"{k} {v:.4g}" for k, v in rec.items() if k.endswith("loss") and v is not None)
        run.say(
            f"{n:>8d} steps  {sps:7.0f} env steps/s  {rec['gradient_steps_per_s']:6.0f} grad steps/s  reward "
            f"{_num(rec['mean_reward']):8.1f}  success {_num(rec['success_rate']):.2f}  "
            + (figures + "  " if figures else "")
            + f"ETA {eta / 60:5.1f} min"
        )
        return True


class EvalKeepBest(Periodic):
    """Every ``every`` env steps: a deterministic evaluation on ``episodes`` episodes (seeds 50 000 + i); the best
    policy so far (by success, then reward) is kept as ``best_policy.npz`` and ``best.json``."""

    def __init__(self, every: int, episodes: int, on_eval: Callable[[int, dict[str, float]], None] | None) -> None:
        super().__init__(every)
        self.episodes, self.on_eval = episodes, on_eval

    def on_advance(self, run: TrainingRun, adv: Advance) -> bool:
        if self.due(run):
            run.evaluate(self.episodes, self.on_eval)
        return True


class CheckpointEvery(Periodic):
    """Every ``every`` env steps: a checkpoint and ``train.json`` with status ``running``."""

    def on_advance(self, run: TrainingRun, adv: Advance) -> bool:
        if self.due(run):
            run.checkpoint()
        return True


class TimeLimit(Callback):
    """Stops the run after ``minutes`` of wall time (noted in the run record's meta)."""

    def __init__(self, minutes: float) -> None:
        self.minutes = minutes

    def on_advance(self, run: TrainingRun, adv: Advance) -> bool:
        if not run.out_of_time():
            return True
        run.meta["stopped"] = f"the {self.minutes} min budget ran out at {run.trainer.steps} env steps"
        return False


def _num(v: float | None) -> float:
    return float("nan") if v is None else v


def resumed_note(ck: Checkpoint, progress: bool, what: str) -> dict[str, Any]:
    """Say what a run resumed from (stderr with ``progress``); the dict goes into the run record's meta."""
    if progress:
        print(f"resumed from {ck.describe()}: {what}", file=sys.stderr)
    return {"checkpoint": str(ck.folder / "checkpoint.json"), "generation": ck.generation, "steps": ck.steps}


class TrainingRun:
    """The loop's state: the run record (meta, history, best evaluation), the output folder, the clock."""

    def __init__(
        self,
        cfg: TrainConfig,
        out: pathlib.Path,
        trainer: Trainer,
        callbacks: Sequence[Callback],
        progress: bool = True,
    ) -> None:
        self.cfg, self.out, self.trainer, self.callbacks, self.progress = cfg, out, trainer, list(callbacks), progress
        self.t_start = time.perf_counter()
        self.meta: dict[str, Any] = {
            "map": cfg.map,
            "robot": robot_record(trainer.env_config),
            "beams": cfg.beams,
            "method": cfg.method,
            "seed": cfg.seed,
            "command": train_command(cfg, out),
            "config_changes": config_changes(cfg),
            **trainer.meta(),
        }
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] = {}
        self.last_eval: tuple[int, dict[str, float]] | None = None
        self.last_checkpoint = -1
        self.writer: Any = None

    # -- what callbacks use
    def say(self, text: str) -> None:
        if self.progress:
            print(text, file=sys.stderr)

    def out_of_time(self) -> bool:
        m = self.cfg.max_minutes
        return m is not None and time.perf_counter() - self.t_start > 60.0 * m

    def scalars(self, section: str, rec: dict[str, Any]) -> None:
        """``rec``'s numbers as TensorBoard scalars ``section/name`` at the current step."""
        if self.writer is None:
            return
        for k, v in rec.items():
            if k != "steps" and isinstance(v, (int, float)) and not isinstance(v, bool):
                self.writer.add_scalar(f"{section}/{k}", v, self.trainer.steps)
        self.writer.flush()

    def policy(self) -> NumpyPolicy:
        return self.trainer.policy({**self.meta, "steps": self.trainer.steps})

    def evaluate(self, episodes: int, on_eval: Callable[[int, dict[str, float]], None] | None = None) -> None:
        """Evaluate the current policy, record it, keep it if it is the best so far."""
        n = self.trainer.steps
        pol = self.policy()
        ev = evaluate_vector(pol, self.trainer.env_config, episodes, EVAL_SEED)
        self.last_eval = (n, ev)
        self.history.append({"steps": n, "eval": ev})
        if on_eval is not None:
            on_eval(n, ev)
        self.keep_if_best(pol, ev)
        self.scalars("eval", ev)
        self.say(f"{n:>8d} steps  eval: success {ev['success_rate']:.2f}, reward {ev['mean_reward']:.1f}")

    def keep_if_best(self, pol: NumpyPolicy, ev: dict[str, float]) -> None:
        if self.best and (ev["success_rate"], ev["mean_reward"]) <= (
            self.best["success_rate"],
            self.best["mean_reward"],
        ):
            return
        self.best = ev | {"steps": self.trainer.steps}
        pol.save(self.out / "best_policy.npz")
        atomic_write_text(self.out / "best.json", json.dumps(self.best))

    def checkpoint(self) -> None:
        """A checkpoint of the trainer with the history and the best evaluation, and ``train.json`` (running)."""
        n = self.trainer.steps
        save_checkpoint(
            self.out, self.trainer.kind, n, self.trainer.parts(), {"history": self.history, "best": self.best}
        )
        self.last_checkpoint = n
        self._write_record({"status": "running", "env_steps": n})

    def _write_record(self, fields: dict[str, Any]) -> None:
        record = {"config": asdict(self.cfg), "meta": self.meta, "best_eval": dict(self.best), "history": self.history}
        atomic_write_text(self.out / "train.json", json.dumps({**fields, **record}, indent=1))

    # -- the loop
    def fit(self, resume: bool) -> dict[str, Any]:
        """Start (or resume) and run the trainer to its end or the time limit; returns the run record."""
        if resume:
            ck = load_checkpoint(self.out, self.trainer.kind)
            what = self.trainer.restore(ck)
            self.history = list(ck.state.get("history", []))
            self.best = dict(ck.state.get("best", {}))
            self.last_checkpoint = ck.steps
            self.meta["resumed_from"] = resumed_note(ck, self.progress, what)
        else:
            self.trainer.start(self.meta, self.say)
            self.last_checkpoint = self.trainer.steps
        if self.cfg.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.out / "tb" / self.cfg.method))
        for cb in self.callbacks:
            cb.on_start(self)
        steps_before = self.trainer.steps
        t_learn = time.perf_counter()
        try:
            while not self.trainer.finished():
                adv = self.trainer.advance(self._until(), self.out_of_time)
                if not all([cb.on_advance(self, adv) for cb in self.callbacks]):
                    break
        finally:
            self.trainer.close()
        learn_s = time.perf_counter() - t_learn
        if self.trainer.steps != self.last_checkpoint:
            self.checkpoint()
        if self.writer is not None:
            self.writer.close()
        return self._finish(steps_before, learn_s)

    def _until(self) -> int:
        """The next env step count at which a callback is due (a trainer that runs in chunks stops there)."""
        return min([cb.next for cb in self.callbacks if isinstance(cb, Periodic)] + [self.trainer.planned])

    def _finish(self, steps_before: int, learn_s: float) -> dict[str, Any]:
        """The last policy evaluated (unless it just was) and written (``policy.npz``), and ``train.json``."""
        n = self.trainer.steps
        policy = self.policy()
        if self.last_eval is not None and self.last_eval[0] == n:
            final = self.last_eval[1]
        else:
            final = evaluate_vector(policy, self.trainer.env_config, self.cfg.eval_episodes, EVAL_SEED)
            self.keep_if_best(policy, final)
        policy.save(self.out / "policy.npz")
        fields = {
            "status": "finished",
            "final_eval": final,
            "env_steps": n,
            "wall_s": time.perf_counter() - self.t_start,
            "learn_s": learn_s,
            "learn_env_steps_per_s": (n - steps_before) / max(learn_s, 1e-9),
        }
        self._write_record(fields)
        summary: dict[str, Any] = json.loads((self.out / "train.json").read_text())
        return summary


def standard_callbacks(
    cfg: TrainConfig, on_eval: Callable[[int, dict[str, float]], None] | None = None
) -> list[Callback]:
    """Progress every ``log_every``, evaluation and keep-best every ``eval_every``, a checkpoint every
    ``checkpoint_every`` env steps, and ``max_minutes``' time limit."""
    cbs: list[Callback] = [
        ProgressLog(cfg.log_every),
        EvalKeepBest(cfg.eval_every, cfg.eval_episodes, on_eval),
        CheckpointEvery(cfg.checkpoint_every),
    ]
    if cfg.max_minutes is not None:
        cbs.append(TimeLimit(cfg.max_minutes))
    return cbs
