"""``OnnxDetector``: a YOLO model exported by :func:`hybridnav.perception.yolo.export_onnx`, run with onnxruntime.

Input frames are RGB uint8 (H, W, 3); they are letterboxed (scaled to fit, padded with grey) to the model's input
size, the decoded boxes are filtered by score, reduced by class-aware NMS and mapped back to frame pixels.
Accepted layout: one output (1, N, 5 + classes) of cx, cy, w, h, objectness, class probabilities (ours). (Models
exported by the official YOLOv7 tooling are not accepted yet.)
"""

from __future__ import annotations

import pathlib

import numpy as np

from hybridnav.perception.threshold import Detection


class OnnxDetector:
    def __init__(
        self,
        path: str | pathlib.Path,
        conf_threshold: float = 0.25,
        iou_threshold: float = 0.45,
        labels: tuple[str, ...] = ("box", "trophy"),
    ) -> None:
        import onnxruntime as ort

        path = pathlib.Path(path)
        if not path.exists():
            raise FileNotFoundError(f"detector model {path} does not exist")
        try:
            self.session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types for corrupt files
            raise ValueError(f"{path}: not a loadable ONNX model ({e})") from e
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        self.in_h, self.in_w = int(inp.shape[2]), int(inp.shape[3])
        self.conf = conf_threshold
        self.iou = iou_threshold
        self.labels = labels

    def detect(self, frame: np.ndarray) -> list[Detection]:
        """Detections in frame pixels, best first."""
        import torch

        from hybridnav.perception.yolo import postprocess

        a = np.asarray(frame)
        if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
            raise ValueError(f"expected an RGB frame of shape (H, W, 3), got {a.shape}")
        if a.dtype != np.uint8:
            raise ValueError(f"expected a uint8 RGB frame, got dtype {a.dtype}")
        h, w = a.shape[:2]
        scale = min(self.in_h / h, self.in_w / w)
        nh, nw = max(1, round(h * scale)), max(1, round(w * scale))
        if (nh, nw) != (h, w):
            from PIL import Image

            a = np.asarray(Image.fromarray(a).resize((nw, nh), Image.Resampling.BILINEAR))
        canvas = np.full((self.in_h, self.in_w, 3), 114, dtype=np.uint8)
        canvas[:nh, :nw] = a
        x = canvas.transpose(2, 0, 1)[None].astype(np.float32) / 255.0
        (boxes,) = self.session.run(None, {self.input_name: x})
        (dets,) = postprocess(torch.from_numpy(boxes), self.conf, self.iou)
        out = []
        for x0, y0, x1, y1, score, c in dets.tolist():
            left = int(np.clip(round(x0 / scale), 0, w - 1))
            right = int(np.clip(round(x1 / scale), 0, w - 1))
            top = int(np.clip(round(y0 / scale), 0, h - 1))
            bottom = int(np.clip(round(y1 / scale), 0, h - 1))
            label = self.labels[int(c)] if int(c) < len(self.labels) else str(int(c))
            out.append(Detection(left, top, right, bottom, float(score), label))
        return out
