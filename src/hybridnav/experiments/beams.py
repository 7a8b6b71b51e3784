"""The paper's training experiments as one command (``hybridnav experiment beams``).

LiDAR count (Figs. 13, 15, 17): episode reward against env steps for 24 / 50 / 100 beams on each map; SAC vs
SAC+BC (Figs. 14, 16, 18): the same with and without BC pretraining. Every (map, beams, method, seed) run is a
``hybridnav train`` run in ``out/runs/<map>_<beams>_<method>_s<seed>``; a finished run is not trained again, so an
interrupted experiment continues where it stopped. Written: ``curves.csv`` (one row per logged point), and per
map ``<map>_beams.png`` (SAC, one line per beam count) and ``<map>_bc.png`` (SAC vs SAC+BC per beam count), each
the mean over seeds with the min-max band; ``summary.md`` / ``summary.json`` with the final numbers.
"""

from __future__ import annotations

import csv
import json
import pathlib
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from hybridnav.io import atomic_open, atomic_path, atomic_write_text
from hybridnav.learning.checkpoint import has_checkpoint
from hybridnav.learning.config import TrainConfig
from hybridnav.learning.train import train


def run_name(map_name: str, beams: int, method: str, seed: int) -> str:
    return f"{map_name}_{beams}_{method}_s{seed}"


#: what one training declares to Ray (bytes): the replay buffer (up to 250 MB at 100 beams), JAX and the envs
TRAINING_MEMORY = 3 * 2**30


def _train_cell(cfg: TrainConfig, run_dir: pathlib.Path, progress: bool) -> None:
    from hybridnav.threads import single_blas_thread, single_thread_xla

    single_blas_thread()
    single_thread_xla()
    train(cfg, run_dir, resume=has_checkpoint(run_dir), progress=progress)


def _train_all(todo: list[tuple[TrainConfig, pathlib.Path]], backend: Any, progress: bool, t0: float) -> None:
    """The unfinished trainings: one after the other here, or as Ray tasks."""
    if not todo:
        return
    if backend is None or backend.name != "ray":
        for cfg, run_dir in todo:
            train(cfg, run_dir, resume=has_checkpoint(run_dir), progress=progress)
        return
    from hybridnav.config import WorkerDiedError
    from hybridnav.distributed import import_ray, ray_init
    from hybridnav.errors import HybridnavError

    ray = import_ray()
    from ray.exceptions import RayError, RayTaskError

    started = ray_init(backend.address)
    try:
        cpus = min(2.0, float(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(num_cpus=cpus, memory=TRAINING_MEMORY)(_train_cell)
        pending = {task.remote(cfg, run_dir.resolve(), False): run_dir.name for cfg, run_dir in todo}
        done = 0
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            name = pending.pop(ready[0])
            try:
                ray.get(ready[0])
            except RayTaskError as e:
                if isinstance(e.cause, HybridnavError):
                    raise e.cause from None
                raise WorkerDiedError(f"training {name} failed on Ray: {type(e.cause).__name__}: {e.cause}") from None
            except RayError as e:
                raise WorkerDiedError(f"training {name} died on Ray ({type(e).__name__})") from None
            done += 1
            if progress:
                el = time.perf_counter() - t0
                eta = el / done * len(pending)
                print(f"[ray] {name} done: {done}/{done + len(pending)}, {el / 60:.1f} min, ETA {eta / 60:.1f} min",
                      file=sys.stderr)  # fmt: skip
    finally:
        if started:
            ray.shutdown()


def _finished(summary_path: pathlib.Path, cfg: TrainConfig) -> bool:
    """Whether the training whose train.json is ``summary_path`` ran ``cfg`` to its end (not running, all its
    steps, the same configuration)."""
    if not summary_path.exists():
        return False
    prev = json.loads(summary_path.read_text())
    return bool(
        prev.get("status") != "running"
        and prev.get("env_steps", 0) >= cfg.steps
        and prev.get("config", {}) == json.loads(json.dumps(asdict(cfg)))
    )


def beams_experiment(
    out: str | pathlib.Path,
    maps: Sequence[str] = ("map1", "map2", "map3"),
    beams: Sequence[int] = (24, 50, 100),
    methods: Sequence[str] = ("sac", "sac_bc"),
    seeds: Sequence[int] = (0, 1, 2),
    base: TrainConfig | None = None,
    progress: bool = True,
    backend: Any = None,
) -> dict[str, Any]:
    """Train every combination (skipping finished ones) and write the curves, plots and summary. ``backend``: a
    :class:`~hybridnav.distributed.Backend`; with Ray the trainings run as Ray tasks of 2 CPUs each (the
    simulator's core and the update's), in parallel across the cluster (``out`` on a file system they share)."""
    out = pathlib.Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    base = base or TrainConfig()
    rows: list[dict[str, Any]] = []
    finals: list[dict[str, Any]] = []
    combos = [(m, b, meth, s) for m in maps for b in beams for meth in methods for s in seeds]
    t0 = time.perf_counter()
    todo: list[tuple[TrainConfig, pathlib.Path]] = []
    for k, (m, b, meth, s) in enumerate(combos):
        run_dir = out / "runs" / run_name(m, b, meth, s)
        summary_path = run_dir / "train.json"
        cfg = replace(base, map=m, beams=b, method=meth, seed=s)  # type: ignore[arg-type]
        done = _finished(summary_path, cfg)
        if progress:
            el = time.perf_counter() - t0
            print(
                f"[{k + 1}/{len(combos)}] {run_name(m, b, meth, s)}{' (done)' if done else ''}  "
                f"elapsed {el / 60:.1f} min",
                file=sys.stderr,
            )
        if not done:
            todo.append((cfg, run_dir))
    _train_all(todo, backend, progress, t0)
    for m, b, meth, s in combos:
        summary = json.loads((out / "runs" / run_name(m, b, meth, s) / "train.json").read_text())
        cell = {"map": m, "beams": b, "method": meth, "seed": s}
        rows += [
            {**cell, "steps": h["steps"], "mean_reward": h["mean_reward"], "success_rate": h["success_rate"],
             "wall_s": h["wall_s"]}
            for h in summary["history"]
            if h.get("mean_reward") is not None
        ]  # fmt: skip
        finals.append(
            {
                **cell,
                "env_steps": summary["env_steps"],
                "wall_min": summary["wall_s"] / 60,
                "final_success": summary["final_eval"]["success_rate"],
                "final_reward": summary["final_eval"]["mean_reward"],
                "best_success": summary.get("best_eval", {}).get("success_rate"),
            }
        )
    with atomic_open(out / "curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["map"])
        w.writeheader()
        w.writerows(rows)
    for m in maps:
        _plot(rows, m, "sac" if "sac" in methods else methods[0], beams, out / f"{m}_beams.png", by="beams")
        if len(methods) > 1:
            _plot(rows, m, None, beams, out / f"{m}_bc.png", by="method")
    result = {"config": asdict(base), "maps": list(maps), "beams": list(beams), "methods": list(methods)}
    result |= {"seeds": list(seeds), "runs": finals}
    atomic_write_text(out / "summary.json", json.dumps(result, indent=1))
    atomic_write_text(out / "summary.md", _markdown(finals))
    return result


def _curve(rows: list[dict[str, Any]], **match: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, min and max over seeds of the reward curve of the runs matching ``match``, at common steps."""
    by_seed: dict[int, dict[int, float]] = {}
    for r in rows:
        if all(r[k] == v for k, v in match.items()):
            by_seed.setdefault(r["seed"], {})[r["steps"]] = r["mean_reward"]
    if not by_seed:
        e = np.zeros(0)
        return e, e, e, e
    steps = sorted(set.intersection(*(set(d) for d in by_seed.values())))
    y = np.array([[d[s] for s in steps] for d in by_seed.values()])
    return np.array(steps), y.mean(0), y.min(0), y.max(0)


def _plot(
    rows: list[dict[str, Any]], map_name: str, method: str | None, beams: Sequence[int], path: pathlib.Path, by: str
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if by == "beams":
        fig, axes = plt.subplots(1, 1, figsize=(6, 4))
        axs = [axes]
        for b in beams:
            x, mu, lo, hi = _curve(rows, map=map_name, beams=b, method=method)
            if len(x):
                axs[0].plot(x, mu, label=f"{b} beams")
                axs[0].fill_between(x, lo, hi, alpha=0.2)
        axs[0].set_title(f"{map_name}: {method}, LiDAR beams")
    else:
        fig, axs_arr = plt.subplots(1, len(beams), figsize=(5 * len(beams), 4), squeeze=False)
        axs = list(axs_arr[0])
        for ax, b in zip(axs, beams, strict=True):
            for meth in ("sac", "sac_bc"):
                x, mu, lo, hi = _curve(rows, map=map_name, beams=b, method=meth)
                if len(x):
                    ax.plot(x, mu, label="SAC+BC" if meth == "sac_bc" else "SAC")
                    ax.fill_between(x, lo, hi, alpha=0.2)
            ax.set_title(f"{map_name}, {b} beams: SAC vs SAC+BC")
    for ax in axs:
        ax.set_xlabel("env steps")
        ax.set_ylabel("episode reward (mean of last 100)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def _markdown(finals: list[dict[str, Any]]) -> str:
    lines = [
        "| map | beams | method | seed | env steps | minutes | final success | final reward | best success |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in finals:
        best = "" if r["best_success"] is None else f"{r['best_success']:.2f}"
        lines.append(
            f"| {r['map']} | {r['beams']} | {r['method']} | {r['seed']} | {r['env_steps']} | {r['wall_min']:.1f} | "
            f"{r['final_success']:.2f} | {r['final_reward']:.1f} | {best} |"
        )
    return "\n".join(lines) + "\n"
