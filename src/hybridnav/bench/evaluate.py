"""``hybridnav bench evaluate``: what one control step of an evaluation costs under ``--conditions paper`` (the
shipped YOLO on every camera frame, AMCL, latency), against one batch-1 inference of that detector measured in the
same run (``hybridnav bench detect``'s figure: :meth:`OnnxDetector.detect` on map 2's frames, onnxruntime on every
core), so that the ratio holds on a machine whose speed varies from day to day.

Per method and map: the episodes' control steps, the wall time, the CPU time per step as the wall time x the machine's
cores / the steps (the figure the targets name) and as measured (this process and its workers), and the ratio to the
inference. With ``profile``, each method also runs a few episodes in this process under cProfile, and the
exclusive time of every function is summed by the part it belongs to (:data:`PARTS`), in ms per control step.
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
    out: dict[str, float] = {}

    def add(func: Any, seconds: float, depth: int) -> None:
        filename, _, name = func
        part = _part(filename if filename != "~" else name, name)
        entry = raw.get(func)
        callers = entry[4] if entry is not None else {}
        total = sum(c[2] for c in callers.values()) if callers else 0.0
        if part is None and depth < 20 and total > 0:
            for caller, c in callers.items():
                add(caller, seconds * c[2] / total, depth + 1)
            return
        key = part or OTHER
        out[key] = out.get(key, 0.0) + seconds

    for func, (_, _, tottime, _, _) in raw.items():
        add(func, tottime, 0)
    return {k: 1000.0 * v / max(steps, 1) for k, v in sorted(out.items(), key=lambda kv: -kv[1])}


def inference_ms(frames: int = 50, repeats: int = 4) -> dict[str, Any]:
    """``bench detect``'s shipped-model record: batch-1 latency of :meth:`OnnxDetector.detect` (ms)."""
    from hybridnav.bench.detect import bench_detect

    (rec,) = [r for r in bench_detect(frames, repeats, full=False) if r["detector"] == "onnx shipped"]
    return rec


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
    ref = inference_ms()
    det_ms = float(ref["median_ms"])
    records: list[dict[str, Any]] = [{"what": "inference", "detector": "onnx shipped", "batch": 1, **ref}]
    if progress:
        progress(records[0])
    # the reference again after each run: a shared machine's speed drifts within minutes, so each run's ratio
    # is to the mean of the inferences measured just before and just after it
    before = det_ms
    nproc = workers or min(cores, 8)
    for m in maps:
        for meth in methods:
            run = _paper_run(meth, m, episodes, seed, backend=Backend(lockstep=lockstep), workers=nproc)
            # one episode first, in this process: a fresh install compiles (and caches) the kernels here, untimed;
            # the profiles below run after it too
            evaluate(_paper_run(meth, m, 1, seed + 10_000, workers=1, max_steps=50), progress=False)
            c0, t0 = _cpu_s(), time.perf_counter()
            _, recs = evaluate(run, progress=False)
            wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
            after = float(inference_ms()["median_ms"])
            det_ms, before = 0.5 * (before + after), after
            steps = sum(r.steps for r in recs)
            rec = {
                "what": "evaluate", "method": meth, "map": m, "episodes": episodes,
                "detector": _detector(meth) or "none", "workers": nproc, "lockstep": lockstep, "steps": steps,
                "wall_s": wall,
                "success": sum(r.success for r in recs) / len(recs),
                "cpu_ms_per_step": 1000.0 * wall * cores / steps, "measured_cpu_ms_per_step": 1000.0 * cpu / steps,
                "inference_ms": det_ms, "inference_after_ms": after,
                "ratio_to_inference": 1000.0 * wall * cores / steps / det_ms, "cores": cores,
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
