"""``hybridnav bench evaluate``: what one control step of an evaluation costs under ``--conditions paper`` (the
shipped YOLO on every camera frame, AMCL, latency), against one inference of that detector measured in the same run,
so that the ratio holds on a machine whose speed varies from day to day.

The yardstick (:func:`yardstick_ms`): one batch-1 :meth:`OnnxDetector.detect` of the shipped model on one thread,
the 10th percentile over 300 frames after a warm-up (steadier than the median on all cores, which swings with
what else the machine does), measured before the first run and after each.

Per method and map the cost is the marginal one: the run of ``episodes`` episodes minus the run of its first
``episodes // 4`` (the same seeds), so start-up, worker spawning and compilation cancel: CPU per step = the
difference of the CPU time (this process and its workers) over the difference of the control steps; also as the
wall time x the cores. The ratio is to the mean of the yardsticks just before and after the pair. With
``profile``, each method also runs a few episodes in this process under cProfile, and the exclusive time of every
function is summed by the part it belongs to (:data:`PARTS`), in ms per control step.
"""

from __future__ import annotations

import cProfile
import os
import pstats
import resource
import time
from collections.abc import Callable, Sequence
from typing import Any

#: the parts of a control step, by the module (or function) the time is spent in; first match wins
PARTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("inference (onnxruntime)", ("onnxruntime",)),
    ("detector pre/post", ("perception/onnx_detector", "perception/postprocess", "perception/detectors")),
    ("threshold detector", ("perception/threshold",)),
    ("render (camera)", ("render_batch", "refresh_frames", "binarize_columns", "sim/camera", "sim/frames")),
    ("AMCL", ("planning/amcl", "planning/localization")),
    ("DWA", ("planning/dwa", "planning/wavefront")),
    ("costmap", ("planning/costmap",)),
    ("tracker", ("planning/tracker",)),
    ("A* / navigator", ("planning/", "navigation/classical", "navigation/map_frame")),
    ("policy", ("navigation/policy", "policy/", "learning/")),
    ("hybrid switch + shield", ("navigation/hybrid",)),
    ("simulator step", ("sim/", "envs/")),
)


OTHER = "other (the loop, the observation, Python)"


def _part(filename: str, func: str) -> str | None:
    """The part a function of ours belongs to; None for library code (NumPy, builtins, the standard library),
    whose time goes to the part that called it."""
    where = filename.replace("\\", "/")
    for name, keys in PARTS:
        if any(k in where or k == func for k in keys):
            return name
    return OTHER if "hybridnav" in where else None


def profile_parts(stats: pstats.Stats, steps: int) -> dict[str, float]:
    """Exclusive time per part (ms per control step) of a profile of ``steps`` control steps. A library
    function's time is split among its callers by the time each call site spent in it, up the stack to the first
    function of ours (a NumPy reduction inside DWA counts as DWA)."""
    raw: dict[Any, tuple[Any, ...]] = stats.stats  # type: ignore[attr-defined]
    shares: dict[Any, dict[str, float]] = {}

    def share(func: Any, visiting: frozenset[Any]) -> dict[str, float]:
        """How a function's time splits among the parts (each function worked out once; a cycle counts as OTHER)."""
        if func in shares:
            return shares[func]
        filename, _, name = func
        part = _part(filename if filename != "~" else name, name)
        entry = raw.get(func)
        callers = entry[4] if entry is not None else {}
        total = sum(c[2] for c in callers.values()) if callers else 0.0
        if part is not None or total <= 0 or func in visiting:
            out = {part or OTHER: 1.0}
        else:
            out = {}
            for caller, c in callers.items():
                for key, f in share(caller, visiting | {func}).items():
                    out[key] = out.get(key, 0.0) + f * c[2] / total
        if func not in visiting:
            shares[func] = out
        return out

    out: dict[str, float] = {}
    for func, (_, _, tottime, _, _) in raw.items():
        for key, f in share(func, frozenset()).items():
            out[key] = out.get(key, 0.0) + tottime * f
    return {k: 1000.0 * v / max(steps, 1) for k, v in sorted(out.items(), key=lambda kv: -kv[1])}


def yardstick_ms(frames: int = 300, warmup: int = 30) -> dict[str, Any]:
    """One batch-1 inference of the shipped YOLO on one onnxruntime thread (ms): the 10th percentile and the median
    over ``frames`` frames of map 2 after ``warmup`` untimed ones."""
    import numpy as np

    from hybridnav.bench.detect import bench_frames
    from hybridnav.perception.detectors import shipped_model_path
    from hybridnav.perception.onnx_detector import OnnxDetector

    det = OnnxDetector(shipped_model_path(), threads=1)
    imgs = bench_frames(50)
    for k in range(warmup):
        det.detect(imgs[k % len(imgs)])
    times = []
    for k in range(frames):
        t0 = time.perf_counter()
        det.detect(imgs[k % len(imgs)])
        times.append(time.perf_counter() - t0)
    ms = 1000.0 * np.asarray(times)
    return {"p10_ms": float(np.percentile(ms, 10)), "median_ms": float(np.median(ms)), "frames": frames,
            "threads": 1}  # fmt: skip


def _cpu_s() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _detector(method: str) -> str | None:
    """The shipped YOLO for a method with a camera; None for one without."""
    from hybridnav.navigation.factory import method_spec

    return "onnx" if "detector" in method_spec(method).reads else None


def _paper_run(method: str, map_name: str, episodes: int, seed: int, **kw: Any) -> Any:
    """A run of ``method`` under ``--conditions paper``, with the shipped YOLO where the method has a camera."""
    from hybridnav.conditions import paper_conditions
    from hybridnav.eval.spec import RunSpec

    return RunSpec.create(method, map_name, episodes, seed, detector=_detector(method), conditions=paper_conditions(),
                          **kw)  # fmt: skip


def bench_evaluate(
    methods: Sequence[str] = ("sac_bc", "hybrid"),
    maps: Sequence[str] = ("map2",),
    episodes: int = 50,
    seed: int = 0,
    workers: int | None = None,
    lockstep: int = 1,
    profile: int = 0,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Records (see the module docstring): first the inference reference, then one per method and map, then with
    ``profile`` episodes one profile record per method (on the first map)."""
    from hybridnav.distributed import Backend
    from hybridnav.eval.runner import evaluate

    cores = os.cpu_count() or 1
    ref = yardstick_ms()
    records: list[dict[str, Any]] = [{"what": "inference", "detector": "onnx shipped", "batch": 1, **ref}]
    if progress:
        progress(records[0])
    # the yardstick again after each pair of runs: a shared machine's speed drifts within minutes, so each ratio is
    # to the mean of the yardsticks just before and just after it
    before = det_ms = float(ref["p10_ms"])
    nproc = workers or min(cores, 8)
    short = max(1, episodes // 4)
    for m in maps:
        for meth in methods:
            # one episode first, in this process: a fresh install compiles (and caches) the kernels here, untimed
            evaluate(_paper_run(meth, m, 1, seed + 10_000, workers=1, max_steps=50), progress=False)
            runs = []
            for n in (short, episodes):
                run = _paper_run(meth, m, n, seed, backend=Backend(lockstep=lockstep), workers=nproc)
                c0, t0 = _cpu_s(), time.perf_counter()
                _, recs = evaluate(run, progress=False)
                runs.append((time.perf_counter() - t0, _cpu_s() - c0, sum(r.steps for r in recs), recs))
            after = float(yardstick_ms()["p10_ms"])
            det_ms, before = 0.5 * (before + after), after
            (wall_a, cpu_a, steps_a, _), (wall_b, cpu_b, steps_b, recs) = runs
            steps = max(steps_b - steps_a, 1)
            cpu_ms = 1000.0 * (cpu_b - cpu_a) / steps
            rec = {
                "what": "evaluate", "method": meth, "map": m, "episodes": episodes, "short_episodes": short,
                "detector": _detector(meth) or "none", "workers": nproc, "lockstep": lockstep, "steps": steps_b,
                "marginal_steps": steps_b - steps_a, "wall_s": wall_b,
                "success": sum(r.success for r in recs) / len(recs), "cpu_ms_per_step": cpu_ms,
                "wall_cores_ms_per_step": 1000.0 * (wall_b - wall_a) * cores / steps,
                # the short run's CPU less its steps' share: start-up, spawning, compilation
                "start_up_cpu_s": cpu_a - cpu_ms * steps_a / 1000.0,
                "inference_ms": det_ms, "inference_after_ms": after,
                "ratio_to_inference": cpu_ms / det_ms, "cores": cores,
            }  # fmt: skip
            records.append(rec)
            if progress:
                progress(rec)
    for meth in methods if profile else ():
        run = _paper_run(meth, maps[0], profile, seed, workers=1)
        prof = cProfile.Profile()
        prof.enable()
        _, recs = evaluate(run, progress=False)
        prof.disable()
        steps = sum(r.steps for r in recs)
        parts = profile_parts(pstats.Stats(prof), steps)
        rec = {"what": "profile", "method": meth, "map": maps[0], "episodes": profile, "steps": steps,
               "ms_per_step": parts, "total_ms_per_step": sum(parts.values()), "inference_ms": det_ms}  # fmt: skip
        records.append(rec)
        if progress:
            progress(rec)
    return records
