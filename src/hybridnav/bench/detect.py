"""``hybridnav bench detect``: per-frame latency of the target detectors on this CPU.

The same rendered camera frames (160 x 120, map 2, the target in view in most of them) go through the paper's
threshold detector and the shipped ONNX YOLO-v7-tiny (``OnnxDetector.detect``: letterbox, onnxruntime, decoding,
NMS, boxes back in frame pixels). With PyTorch installed, the published-width network (6 M parameters, untrained:
latency only) is exported and timed too, at 160 x 128 and at YOLOv7's usual 640 x 640, as a user's own weights
would run. Each figure is the median (and 95th percentile) over frames, after a warm-up.
"""

from __future__ import annotations

import math
import os
import pathlib
import statistics
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hybridnav.bench import timing_ms


def bench_frames(n: int = 50, seed: int = 0) -> list[np.ndarray]:
    """``n`` rendered frames from map 2, the robot turned towards the target (seeded)."""
    from hybridnav.envs.nav import NavEnv

    env = NavEnv(map="map2", frames=True)
    frames = []
    for s in range(n):
        _, info = env.reset(seed=seed + s)
        x, y, _ = info["pose"]
        gx, gy = info["goal"]
        _, info = env.reset(options={"start": (x, y, math.atan2(gy - y, gx - x)), "goal": (gx, gy)})
        frames.append(np.ascontiguousarray(info["frame"]))
    return frames


def _time(fn: Callable[[np.ndarray], Any], frames: list[np.ndarray], repeats: int) -> dict[str, float]:
    for f in frames[:5]:
        fn(f)  # warm-up (first-call allocations, onnxruntime's arena)
    times = []
    for _ in range(repeats):
        for f in frames:
            t0 = time.perf_counter()
            fn(f)
            times.append(time.perf_counter() - t0)
    return {**timing_ms(times), "frames": len(times), "fps": 1.0 / statistics.median(times)}


def bench_detect(
    frames: int = 50, repeats: int = 4, full: bool = True, progress: Callable[[dict[str, Any]], None] | None = None
) -> list[dict[str, Any]]:
    """Latency records (see the module docstring)."""
    from hybridnav.perception.detectors import SHIPPED_MODEL, shipped_model_path
    from hybridnav.perception.onnx_detector import OnnxDetector
    from hybridnav.perception.threshold import ThresholdDetector

    imgs = bench_frames(frames)
    h, w = imgs[0].shape[:2]
    threads = os.cpu_count()
    records: list[dict[str, Any]] = []

    def add(name: str, fn: Callable[[np.ndarray], Any], **extra: Any) -> None:
        rec = {"detector": name, "frame": f"{w}x{h}", "cpu_threads": threads, **extra, **_time(fn, imgs, repeats)}
        records.append(rec)
        if progress:
            progress(rec)

    thr = ThresholdDetector()
    add("threshold", thr.detect)
    shipped = OnnxDetector(shipped_model_path())
    add("onnx shipped", shipped.detect, model=SHIPPED_MODEL, input=f"{shipped.in_w}x{shipped.in_h}")
    if full:
        try:
            from hybridnav.perception.yolo import YoloV7Tiny, export_onnx
        except ImportError:  # PyTorch is an extra
            return records
        with tempfile.TemporaryDirectory() as tmp:
            model = YoloV7Tiny(classes=2, width=1.0).eval()
            for ih, iw in ((128, 160), (640, 640)):
                path = pathlib.Path(tmp) / f"full_{iw}.onnx"
                export_onnx(model, path, height=ih, width=iw)
                det = OnnxDetector(path)
                add("onnx width 1.0 (untrained)", det.detect, model="YOLOv7-tiny 6.0 M", input=f"{iw}x{ih}")
    return records
