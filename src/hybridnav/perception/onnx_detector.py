"""``OnnxDetector``: a YOLO model in ONNX, run with onnxruntime (NumPy only, no PyTorch).

Frames are RGB uint8 (H, W, 3). They are letterboxed to the model's input size (scaled to fit, keeping the aspect
ratio, padded with grey 114), run, decoded, filtered by score, reduced by class-aware NMS and mapped back to frame
pixels.

Accepted export layouts (found from the model's outputs, see :func:`hybridnav.perception.yolo.export_onnx`):

- ``hybridnav``: ours; one output (1, N, 5 + classes) of cx, cy, w, h, objectness, class probabilities; class names
  and the letterbox placement come from the model's metadata.
- ``yolov7-grid``: the official YOLOv7 ``export.py --grid``: output (1, N, 5 + classes) as above (any further raw
  outputs are ignored).
- ``yolov7-raw``: the official ``export.py`` without ``--grid``: three raw head outputs (1, 3, H/s, W/s, 5 + classes)
  of logits at strides 8, 16, 32, decoded here with ``anchors`` (default: YOLOv7 / YOLOv7-tiny's published ones;
  pass yours if you trained with others).
- ``yolov7-end2end``: the official ``export.py --grid --end2end --max-wh N`` (onnxruntime NMS inside the graph):
  output (K, 7) of batch, x0, y0, x1, y1, class, score; the NMS and score thresholds baked in at export apply too.

Not accepted: ``--end2end`` without ``--max-wh`` and ``--include-nms``, which need TensorRT's EfficientNMS plugin
(onnxruntime cannot run it); re-export with ``--grid`` or ``--grid --end2end --max-wh 640``. Official exports have
no class names: pass ``labels``. They were trained with centred letterbox padding, which is used unless the
model's metadata says ``letterbox: top-left``. A model with dynamic input sizes runs at ``input_size`` (default
640 x 640, YOLOv7's).
"""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from hybridnav.perception.postprocess import ANCHORS, STRIDES, decode_raw, postprocess
from hybridnav.perception.threshold import Detection


class OnnxDetector:
    """Detections from an ONNX YOLO model; see the module docstring for the layouts it reads.

    ``conf_threshold`` and ``iou_threshold`` are the score filter and NMS overlap; ``labels`` name the classes
    (default: the model's metadata, else the class index); ``anchors`` (3 strides x 3 x (w, h) input pixels) decode
    the ``yolov7-raw`` layout; ``input_size`` (height, width) is used when the model's input size is dynamic;
    ``threads``: onnxruntime's intra-op threads (None: all cores; 1 in each of several worker processes)."""

    def __init__(
        self,
        path: str | pathlib.Path,
        conf_threshold: float = 0.25,
        iou_threshold: float = 0.45,
        labels: Sequence[str] | None = None,
        anchors: Sequence[object] = ANCHORS,
        input_size: tuple[int, int] = (640, 640),
        threads: int | None = None,
    ) -> None:
        import onnxruntime as ort

        path = pathlib.Path(path)
        if not path.exists():
            raise FileNotFoundError(f"detector model {path} does not exist")
        try:
            opts = ort.SessionOptions()
            if threads is not None:
                opts.intra_op_num_threads = threads
                opts.inter_op_num_threads = 1
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            self.session_options = opts
            self.model_path: pathlib.Path | None = path
        except Exception as e:  # onnxruntime raises its own exception types for corrupt files
            hint = ""
            if "TRT" in str(e) or "EfficientNMS" in str(e):
                hint = (
                    "; it uses TensorRT's NMS plugin (YOLOv7 --end2end without --max-wh, or --include-nms): "
                    "re-export with --grid, or --grid --end2end --max-wh 640"
                )
            raise ValueError(f"{path}: not a loadable ONNX model ({e}){hint}") from e
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        self.input_dtype = np.float16 if "float16" in inp.type else np.float32
        shape = inp.shape
        if len(shape) != 4 or (isinstance(shape[1], int) and shape[1] != 3):
            raise ValueError(f"{path}: expected an image input (1, 3, H, W), got {shape}")
        hw = (shape[2], shape[3])
        self.in_h, self.in_w = (int(hw[0]), int(hw[1])) if all(isinstance(v, int) for v in hw) else input_size
        meta = self.session.get_modelmeta().custom_metadata_map
        self.centre_pad = meta.get("letterbox", "centre") != "top-left"
        names = meta.get("names")
        self.labels = tuple(labels) if labels is not None else tuple(names.split(",")) if names else None
        self.anchors = np.asarray(anchors, dtype=np.float64)
        self.layout = self._layout(path)
        self.conf = conf_threshold
        self.iou = iou_threshold
        self._self_test(path)

    def _self_test(self, path: pathlib.Path) -> None:
        """One inference on a grey frame: a model whose outputs are NaN/inf (corrupt or diverged weights) would
        never report a detection, silently; refuse it here instead."""
        x = np.full((1, 3, self.in_h, self.in_w), 0.5, dtype=self.input_dtype)
        try:
            outs = self.session.run(None, {self.input_name: x})
        except Exception as e:  # onnxruntime's own exception types
            raise ValueError(f"{path}: the model fails on a test frame ({e})") from e
        for o, meta in zip(outs, self.session.get_outputs(), strict=True):
            a = np.asarray(o)
            if np.issubdtype(a.dtype, np.floating) and not np.all(np.isfinite(a)):
                raise ValueError(
                    f"{path}: output {meta.name!r} is NaN/inf on a test frame (corrupt or diverged weights); "
                    "export the model again"
                )

    def _layout(self, path: pathlib.Path) -> str:
        outs = self.session.get_outputs()
        names = {o.name for o in outs}
        ranks = [len(o.shape) for o in outs]
        if names & {"num_dets", "det_boxes", "det_scores", "det_classes"}:
            raise ValueError(f"{path}: a TensorRT NMS export (outputs {sorted(names)}); re-export with --grid")
        if ranks[0] == 3:
            return "hybridnav" if outs[0].name == "boxes" else "yolov7-grid"
        if ranks == [2] and outs[0].shape[1] == 7:
            return "yolov7-end2end"
        if len(ranks) == len(STRIDES) and all(r == 5 for r in ranks):
            if self.anchors.shape[:2] != (len(STRIDES), outs[0].shape[1]) or self.anchors.shape[2:] != (2,):
                raise ValueError(f"anchors must be ({len(STRIDES)}, {outs[0].shape[1]}, 2), got {self.anchors.shape}")
            return "yolov7-raw"
        shapes = [o.shape for o in outs]
        raise ValueError(f"{path}: unknown YOLO output layout {shapes}; see OnnxDetector's docstring for the accepted")

    def _letterbox(self, a: np.ndarray) -> tuple[np.ndarray, float, float, float]:
        h, w = a.shape[:2]
        scale = min(self.in_h / h, self.in_w / w)
        nh, nw = max(1, round(h * scale)), max(1, round(w * scale))
        if (nh, nw) != (h, w):
            from PIL import Image

            a = np.asarray(Image.fromarray(a).resize((nw, nh), Image.Resampling.BILINEAR))
        top, left = ((self.in_h - nh) // 2, (self.in_w - nw) // 2) if self.centre_pad else (0, 0)
        x = np.empty((1, 3, self.in_h, self.in_w), dtype=self.input_dtype)
        x[...] = np.float32(114) / np.float32(255.0)  # the grey padding
        # channels first, then / 255 straight into the input: the same floats as dividing the padded canvas
        chw = np.ascontiguousarray(a.transpose(2, 0, 1))
        np.divide(chw, np.float32(255.0), out=x[0, :, top : top + nh, left : left + nw], dtype=np.float32)
        return x, scale, float(left), float(top)

    @staticmethod
    def _check_frame(a: np.ndarray) -> None:
        if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
            raise ValueError(f"expected an RGB frame of shape (H, W, 3), got {a.shape}")
        if a.dtype != np.uint8:
            raise ValueError(f"expected a uint8 RGB frame, got dtype {a.dtype}; convert with .astype(np.uint8)")

    def _decode(self, outs: list[np.ndarray], placements: list[tuple[float, float, float]]) -> list[np.ndarray]:
        """Per image of a run's outputs, (K, 6) rows in frame pixels (``placements``: scale, left, top each)."""
        if self.layout == "yolov7-end2end":
            per = []
            for b in range(len(placements)):
                e = outs[0][outs[0][:, 0] == b]
                d = e[e[:, 6] > self.conf][:, [1, 2, 3, 4, 6, 5]]
                per.append(d[np.argsort(-d[:, 4], kind="stable")])
        else:
            decoded = decode_raw(outs, self.anchors) if self.layout == "yolov7-raw" else outs[0]
            per = postprocess(decoded[: len(placements)], self.conf, self.iou)
        result = []
        for d, (scale, left, top) in zip(per, placements, strict=True):
            d = np.array(d, dtype=np.float32)
            d[:, [0, 2]] = (d[:, [0, 2]] - left) / scale
            d[:, [1, 3]] = (d[:, [1, 3]] - top) / scale
            result.append(d)
        return result

    def raw_detections(self, frame: np.ndarray) -> np.ndarray:
        """(K, 6) float32 rows of x0, y0, x1, y1 (frame pixels, not clipped), score, class; best first."""
        a = np.asarray(frame)
        self._check_frame(a)
        x, scale, left, top = self._letterbox(a)
        outs = [np.asarray(o, dtype=np.float32) for o in self.session.run(None, {self.input_name: x})]
        return self._decode(outs, [(scale, left, top)])[0]

    def batch_session(self) -> Any:
        """A session of this model that takes a batch of images (the model itself when its batch dimension is
        dynamic; else, for our own layout, the graph with its batch size freed); None when there is none (then
        :meth:`detect_batch` runs the frames one by one)."""
        if not hasattr(self, "_batch"):
            self._batch = _batched_session(self)
        return self._batch

    def raw_detections_batch(self, frames: Sequence[np.ndarray]) -> list[np.ndarray]:
        """:meth:`raw_detections` of each frame, the frames run through the model as one batch where it can."""
        session = self.batch_session()
        if session is None or len(frames) < 2:
            return [self.raw_detections(f) for f in frames]
        xs, placements = [], []
        for f in frames:
            a = np.asarray(f)
            self._check_frame(a)
            x, scale, left, top = self._letterbox(a)
            xs.append(x)
            placements.append((scale, left, top))
        outs = [np.asarray(o, dtype=np.float32) for o in session.run(None, {self.input_name: np.concatenate(xs)})]
        return self._decode(outs, placements)

    def detect_batch(self, frames: Sequence[np.ndarray]) -> list[list[Detection]]:
        """:meth:`detect` of each frame, run as one batch (the same detections as one by one, to the last float
        bits of the network's arithmetic)."""
        return [self._detections(f, d) for f, d in zip(frames, self.raw_detections_batch(frames), strict=True)]

    def detect(self, frame: np.ndarray) -> list[Detection]:
        """Detections in frame pixels (boxes clipped to the frame), best first."""
        return self._detections(frame, self.raw_detections(frame))

    def _detections(self, frame: np.ndarray, raw: np.ndarray) -> list[Detection]:
        h, w = np.asarray(frame).shape[:2]
        out = []
        for x0, y0, x1, y1, score, c in raw.tolist():
            k = int(c)
            label = self.labels[k] if self.labels is not None and k < len(self.labels) else str(k)
            out.append(
                Detection(
                    min(max(round(x0), 0), w - 1),
                    min(max(round(y0), 0), h - 1),
                    min(max(round(x1), 0), w - 1),
                    min(max(round(y1), 0), h - 1),
                    float(score),
                    label,
                )
            )
        return out


def _batched_session(det: OnnxDetector) -> Any:
    """See :meth:`OnnxDetector.batch_session`. Our export fixes the batch size to 1 only in the shape constants of
    the Reshapes that carry the image's data (the detection heads and their flattening); those take 0 (the input's
    own size) there instead, and the graph's input and outputs a named batch dimension."""
    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper

    batch = det.session.get_inputs()[0].shape[0]
    if not isinstance(batch, int):
        return det.session
    if det.layout != "hybridnav" or det.model_path is None:
        return None
    model = onnx.load(str(det.model_path))
    g = model.graph
    consts = {n.output[0]: n for n in g.node if n.op_type == "Constant"}
    live = {i.name for i in g.input}
    for n in g.node:
        if any(i in live for i in n.input):
            live.update(n.output)
    for n in g.node:
        if n.op_type != "Reshape" or n.input[0] not in live:
            continue
        c = consts.get(n.input[1])
        if c is None:
            return None
        (t,) = [a for a in c.attribute if a.name == "value"]
        shape = numpy_helper.to_array(t.t).copy()
        if shape.size == 0 or shape[0] != 1:
            return None
        shape[0] = 0
        t.t.CopyFrom(numpy_helper.from_array(shape, t.t.name))
    for vi in [*g.input, *g.output]:
        vi.type.tensor_type.shape.dim[0].dim_param = "batch"
    try:
        onnx.checker.check_model(model)
        return ort.InferenceSession(model.SerializeToString(), det.session_options, providers=["CPUExecutionProvider"])
    except Exception:  # onnx's and onnxruntime's own exception types: fall back to one frame at a time
        return None
