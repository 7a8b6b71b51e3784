"""``hybridnav sweep --config sweep.yaml``: a hyperparameter search over any ``TrainConfig`` field with Ray Tune.

The sweep file::

    base:                        # TrainConfig fields every trial shares
      map: map1
      method: sac
      steps: 60000
      eval_every: 10000
    space:                       # the searched fields: a value, or one distribution
      learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
      batch_size: {choice: [128, 256]}
      gradient_steps: {randint: [4, 9]}      # 4..8
      tau: {uniform: [0.002, 0.01]}
    trials: 8                    # the budget: trials ...
    minutes: 30                  # ... and wall minutes, whichever ends first
    metric: success_rate         # of the periodic deterministic evaluation (or mean_reward)
    scheduler: asha              # early stopping on that evaluation (fifo: none)
    grace_evals: 2               # ASHA: evaluations before a trial can be stopped
    reduction_factor: 2
    cpus_per_trial: 1
    seed: 0

Each trial is a ``train`` into ``OUT/trials/<trial id>``, reporting each periodic evaluation to Tune. The results
(``results.json``, ``results.md``, ``results.png``: every trial's configuration, evaluations and where it stopped),
the best configuration (``best_config.yaml``, a ``--config`` for ``hybridnav train``) and the best policy
(``best_policy.npz``) land in ``OUT``; rewritten as trials finish. Running the same command again resumes an
interrupted sweep (Tune's experiment state in ``OUT/tune``): finished trials are kept, unfinished ones rerun.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import shutil
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from hybridnav.config import ConfigError, check_value, from_mapping, read_yaml, unknown_key_error
from hybridnav.io import atomic_path, atomic_write_text

DISTRIBUTIONS = ("choice", "uniform", "loguniform", "randint")


@dataclass(frozen=True)
class SweepConfig:
    base: Mapping[str, Any] = field(default_factory=dict)
    space: Mapping[str, Any] = field(default_factory=dict)
    trials: int = 8
    minutes: float = 30.0
    metric: Literal["success_rate", "mean_reward"] = "success_rate"
    scheduler: Literal["asha", "fifo"] = "asha"
    grace_evals: int = 2
    reduction_factor: int = 2
    cpus_per_trial: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        from hybridnav.learning.config import TrainConfig

        names = [f.name for f in dataclasses.fields(TrainConfig)]
        for where, block in (("base", self.base), ("space", self.space)):
            for key in block:
                if key not in names:
                    raise unknown_key_error(key, f"the sweep's {where} (TrainConfig)", names)
        if not self.space:
            raise ConfigError("sweep: space is empty; name at least one TrainConfig field to search")
        if self.trials < 1 or not self.minutes > 0 or self.grace_evals < 1 or self.reduction_factor < 2:
            raise ConfigError("sweep: need trials >= 1, minutes > 0, grace_evals >= 1, reduction_factor >= 2")
        if not self.cpus_per_trial > 0:
            raise ConfigError("sweep: cpus_per_trial must be positive")
        for key, spec in self.space.items():
            _check_spec(key, spec)
        # every trial's configuration must be valid: the base with each distribution's ends
        for key, spec in self.space.items():
            for v in _examples(spec):
                from_mapping(TrainConfig, {**self.base, key: v}, where=f"sweep space.{key} = {v!r}")


def _check_spec(key: str, spec: Any) -> None:
    if not isinstance(spec, Mapping):
        return  # a fixed value
    if len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise ConfigError(
            f"sweep space.{key}: give a value or one of {{{' | '.join(DISTRIBUTIONS)}: ...}}, got {spec!r}"
        )
    kind, arg = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(f"sweep space.{key}.choice: expected a non-empty list, got {arg!r}")
        return
    lo, hi = check_value(tuple[float, float], arg, f"sweep space.{key}.{kind} [low, high]")
    if not lo < hi or (kind == "loguniform" and lo <= 0):
        raise ConfigError(f"sweep space.{key}.{kind}: need low < high (and low > 0 for loguniform), got {arg!r}")
    if kind == "randint" and not (float(lo).is_integer() and float(hi).is_integer()):
        raise ConfigError(f"sweep space.{key}.randint: bounds must be integers, got {arg!r}")


def _examples(spec: Any) -> list[Any]:
    if not isinstance(spec, Mapping):
        return [spec]
    kind, arg = next(iter(spec.items()))
    if kind == "choice":
        return list(arg)
    if kind == "randint":
        return [int(arg[0]), int(arg[1]) - 1]
    return [float(arg[0]), float(arg[1])]


def load_sweep(path: str | pathlib.Path) -> SweepConfig:
    data = read_yaml(path, "sweep file")
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: a sweep file is a mapping (base, space, trials, minutes, ...)")
    return from_mapping(SweepConfig, data, where=str(path))


def _search_space(space: Mapping[str, Any]) -> dict[str, Any]:
    from ray import tune

    out: dict[str, Any] = {}
    for key, spec in space.items():
        if not isinstance(spec, Mapping):
            out[key] = spec
            continue
        kind, arg = next(iter(spec.items()))
        out[key] = {
            "choice": lambda a: tune.choice(list(a)),
            "uniform": lambda a: tune.uniform(float(a[0]), float(a[1])),
            "loguniform": lambda a: tune.loguniform(float(a[0]), float(a[1])),
            "randint": lambda a: tune.randint(int(a[0]), int(a[1])),
        }[kind](arg)
    return out


def _trainable(config: dict[str, Any], base: Mapping[str, Any], trials_dir: str) -> None:
    """One trial: ``train`` with the base and this trial's values, each periodic evaluation reported to Tune."""
    from ray import tune

    from hybridnav.learning.checkpoint import has_checkpoint
    from hybridnav.learning.config import TrainConfig
    from hybridnav.learning.train import train
    from hybridnav.threads import single_blas_thread

    single_blas_thread()
    ctx = tune.get_context()
    out = pathlib.Path(trials_dir) / ctx.get_trial_id()
    cfg = from_mapping(TrainConfig, {**base, **config}, where="trial")
    rounds = [0]

    def report(steps: int, ev: dict[str, float]) -> None:
        rounds[0] += 1
        tune.report({**{k: float(v) for k, v in ev.items()}, "env_steps": steps, "evaluations": rounds[0]})

    summary = train(cfg, out, resume=has_checkpoint(out), progress=False, on_eval=report)
    final = summary["final_eval"]
    rounds[0] += 1
    tune.report({**{k: float(v) for k, v in final.items()}, "env_steps": summary["env_steps"], "evaluations": rounds[0],
                 "done": 1.0})  # fmt: skip


def run_sweep(
    sweep: SweepConfig, out: str | pathlib.Path, address: str | None = None, progress: bool = True
) -> dict[str, Any]:
    """Run (or resume) ``sweep`` into ``out``; returns the summary written to ``out/results.json``."""
    import functools

    from hybridnav.distributed import import_ray, ray_init

    ray = import_ray()
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler

    out = pathlib.Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    started = ray_init(address)
    trials_dir = out / "trials"
    exp = out / "tune"
    t0 = time.monotonic()
    try:
        fn = tune.with_resources(
            functools.partial(_trainable, base=dict(sweep.base), trials_dir=str(trials_dir)),
            {"cpu": sweep.cpus_per_trial},
        )
        resumed = tune.Tuner.can_restore(str(exp))
        if resumed:
            if progress:
                print(f"resuming the sweep in {exp}", file=sys.stderr)
            tuner = tune.Tuner.restore(str(exp), trainable=fn, resume_errored=True)
        else:
            scheduler: Any = (
                ASHAScheduler(
                    time_attr="evaluations",
                    grace_period=sweep.grace_evals,
                    reduction_factor=sweep.reduction_factor,
                    max_t=10**6,
                )
                if sweep.scheduler == "asha"
                else FIFOScheduler()  # type: ignore[no-untyped-call]
            )
            from ray.tune.search import BasicVariantGenerator

            tuner = tune.Tuner(
                fn,
                param_space=_search_space(sweep.space),
                tune_config=tune.TuneConfig(
                    metric=sweep.metric,
                    mode="max",
                    num_samples=sweep.trials,
                    scheduler=scheduler,
                    time_budget_s=60.0 * sweep.minutes,
                    search_alg=BasicVariantGenerator(random_state=sweep.seed),
                ),
                run_config=tune.RunConfig(
                    storage_path=str(out),
                    name="tune",
                    verbose=0,
                    callbacks=[_progress(sweep, t0, out, quiet=not progress)],
                ),
            )
        grid = tuner.fit()
        summary = _summarize(sweep, grid, out, resumed)
    finally:
        if started:
            ray.shutdown()
    return summary


def _progress(sweep: SweepConfig, t0: float, out: pathlib.Path, quiet: bool) -> Any:
    """A Tune callback: a line per result (trials running / done, best so far, elapsed, ETA), and the results
    written as trials finish. (Built here: ray.tune is imported only when a sweep runs.)"""
    from ray.tune import Callback

    class Progress(Callback):  # type: ignore[misc]
        def __init__(self, sweep: SweepConfig, t0: float, out: pathlib.Path, quiet: bool = False) -> None:
            self.sweep, self.t0, self.out, self.quiet = sweep, t0, out, quiet
            self.best: tuple[float, str] | None = None

        def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict, **info: Any) -> None:
            score = float(result.get(self.sweep.metric, math.nan))
            if math.isfinite(score) and (self.best is None or score > self.best[0]):
                self.best = (score, trial.trial_id)
            self._line(trials)

        def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            self._line(trials)
            _write_partial(trials, self.out)

        def _line(self, trials: list) -> None:
            if self.quiet:
                return
            running = sum(1 for t in trials if t.status == "RUNNING")
            finished = sum(1 for t in trials if t.status in ("TERMINATED", "ERROR"))
            el = time.monotonic() - self.t0
            rate = el / finished if finished else math.nan
            left = max(0, self.sweep.trials - finished)
            eta = min(60 * self.sweep.minutes - el, rate * left / max(running, 1)) if finished else math.nan
            best = f"{self.best[0]:.3f} ({self.best[1]})" if self.best else "-"
            print(
                f"sweep: {running} running, {finished}/{self.sweep.trials} done, best {self.sweep.metric} "
                f"{best}, {el / 60:.1f} min, ETA {eta / 60:.1f} min",
                file=sys.stderr,
                flush=True,
            )

    return Progress(sweep, t0, out, quiet)


def _trial_rows(trials: list) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for t in trials:
        last = t.last_result or {}
        rows.append(
            {
                "trial": t.trial_id,
                "status": t.status,
                "config": {k: v for k, v in (t.config or {}).items()},
                "success_rate": last.get("success_rate"),
                "mean_reward": last.get("mean_reward"),
                "evaluations": last.get("evaluations"),
                "env_steps": last.get("env_steps"),
                "finished_training": bool(last.get("done")),
            }
        )
    return rows


def _write_partial(trials: list, out: pathlib.Path) -> None:
    atomic_write_text(out / "results.json", json.dumps({"complete": False, "trials": _trial_rows(trials)}, indent=1))


def _summarize(sweep: SweepConfig, grid: Any, out: pathlib.Path, resumed: bool) -> dict[str, Any]:
    import yaml

    rows: list[dict[str, Any]] = []
    for r in grid:
        m = r.metrics or {}
        rows.append(
            {
                "trial": m.get("trial_id"),
                "config": dict(r.config or {}),
                "success_rate": m.get("success_rate"),
                "mean_reward": m.get("mean_reward"),
                "evaluations": m.get("evaluations"),
                "env_steps": m.get("env_steps"),
                "finished_training": bool(m.get("done")),
                "error": str(r.error) if r.error else None,
            }
        )
    scored = [x for x in rows if x[sweep.metric] is not None and x["error"] is None]
    if not scored:
        errors = [x["error"] for x in rows if x["error"]]
        raise ConfigError(f"sweep: no trial reported an evaluation ({len(rows)} trials; first error: {errors[:1]})")
    best = max(scored, key=lambda x: (x[sweep.metric], x["mean_reward"] or -math.inf))
    best_cfg = {**sweep.base, **best["config"]}
    atomic_write_text(out / "best_config.yaml", yaml.safe_dump(best_cfg, sort_keys=True))
    src = out / "trials" / str(best["trial"]) / "best_policy.npz"
    if src.exists():
        with atomic_path(out / "best_policy.npz") as tmp:
            shutil.copyfile(src, tmp)
    # interrupted (Ctrl-C, the budget): trials that never reported; running the same command again resumes them
    complete = all(x[sweep.metric] is not None and x["error"] is None for x in rows)
    summary = {"complete": complete, "resumed": resumed, "metric": sweep.metric, "best": best, "trials": rows,
               "sweep": dataclasses.asdict(sweep)}  # fmt: skip
    atomic_write_text(out / "results.json", json.dumps(summary, indent=1, default=str))
    keys = sorted(sweep.space)
    lines = [
        f"| trial | {' | '.join(keys)} | {sweep.metric} | mean reward | evaluations | env steps |",
        "|" + "---|" * (len(keys) + 5),
    ]
    for x in sorted(scored, key=lambda x: -x[sweep.metric]):
        cfg: dict[str, Any] = x["config"]
        vals = " | ".join(_fmt(cfg.get(k)) for k in keys)
        lines.append(
            f"| {x['trial']} | {vals} | {x[sweep.metric]:.3f} | {_fmt(x['mean_reward'])} | {x['evaluations']} | "
            f"{x['env_steps']} |"
        )
    atomic_write_text(out / "results.md", "\n".join(lines) + "\n")
    _plot(scored, sweep.metric, out / "results.png")
    return summary


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _plot(rows: list[dict[str, Any]], metric: str, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(rows, key=lambda x: -x[metric])
    fig, ax = plt.subplots(figsize=(max(4, 0.6 * len(rows) + 2), 3.5))
    ax.bar(range(len(rows)), [x[metric] for x in rows], color=["#2ca02c" if x["finished_training"] else "#bbbbbb"
                                                              for x in rows])  # fmt: skip
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([str(x["trial"])[-5:] for x in rows], rotation=45, fontsize=7)
    ax.set_ylabel(metric)
    ax.set_title("sweep: trials by their last evaluation (grey: stopped early)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
