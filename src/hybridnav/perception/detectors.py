"""One ``Detector`` interface for every way the navigators find the target, and the names the CLI takes.

``--detector`` values (``evaluate``, ``benchmark``, ``demo``):

- ``threshold`` (default): the paper's simulation detector, :class:`ThresholdDetector`, on the rendered frame.
- ``onnx``: the shipped YOLO-v7-tiny (:func:`shipped_model_path`) through :class:`OnnxDetector`;
  ``onnx:PATH``: any model :class:`OnnxDetector` reads (ours or an official YOLOv7 export).
- ``exact``: no camera at all; the simulator's geometric projection of the target (ground truth, fastest).
"""

from __future__ import annotations

import importlib.resources
import logging
import math
import pathlib
from typing import Protocol

import numpy as np

from hybridnav.config import ConfigError, unknown_name_message
from hybridnav.perception.threshold import Detection, ThresholdDetector
from hybridnav.types import NavObservation

log = logging.getLogger(__name__)

DETECTORS = ("threshold", "onnx", "exact")
SHIPPED_MODEL = "target_yolov7tiny.onnx"


class Detector(Protocol):
    """Finds the target in an RGB uint8 frame (H, W, 3): its detections, best first."""

    def detect(self, frame: np.ndarray) -> list[Detection]: ...


def shipped_model_path() -> pathlib.Path:
    """The ONNX detector shipped in the package (provenance in ``perception/models/README.md``)."""
    return pathlib.Path(str(importlib.resources.files("hybridnav.perception") / "models" / SHIPPED_MODEL))


def make_detector(spec: str | None, threads: int | None = None) -> Detector | None:
    """The detector named by ``spec`` (see the module docstring); None for ``exact``. ``threads``: onnxruntime's
    intra-op threads (None: its default, all cores)."""
    spec = spec or "threshold"
    name, _, path = spec.partition(":")
    if name not in DETECTORS or (path and name != "onnx"):
        raise ConfigError(unknown_name_message("detector", spec, ["threshold", "onnx", "onnx:PATH", "exact"]))
    if name == "exact":
        return None
    if name == "threshold":
        return ThresholdDetector()
    from hybridnav.perception.onnx_detector import OnnxDetector

    try:
        return OnnxDetector(path or shipped_model_path(), threads=threads)
    except (FileNotFoundError, ValueError) as e:
        raise ConfigError(f"detector {spec!r}: {e}") from e


class TargetFinder:
    """The observation's target column from a detector on its camera frame (the best detection's centre by
    Eq. 2, normalized to [-1, 1]); without a detector or a frame, the observation's own column. A detector that
    raises is logged once and counts as "not seen", so that nothing drives on a stale detection."""

    def __init__(self, detector: Detector | None) -> None:
        self.detector = detector
        self._failed = False

    def column(self, obs: NavObservation) -> float | None:
        if self.detector is None or obs.frame is None:
            return obs.target_column
        try:
            found = self.detector.detect(obs.frame)
        except Exception as e:  # a broken detector must not stop the robot on a stale command
            if not self._failed:
                log.warning("detector failed (%s); treating the target as not seen until it recovers", e)
                self._failed = True
            return None
        width = obs.frame.shape[1]
        good = [d for d in found if math.isfinite(d.score) and math.isfinite(d.normalized_center(width))]
        if len(good) < len(found) and not self._failed:
            log.warning("the detector returned NaN/inf detections; they count as not seen (is its model corrupt?)")
            self._failed = True
        if not good:
            return None
        best = max(good, key=lambda d: d.score)
        return float(best.normalized_center(width))
