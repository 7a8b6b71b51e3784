"""YOLO post-processing in NumPy (no PyTorch needed at inference): decoding of raw head outputs, score filtering and
greedy class-aware non-maximum suppression. Boxes are in the network's input pixels (x right, y down)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: YOLOv7 / YOLOv7-tiny's published anchors (w, h in input pixels, for 640-pixel inputs), per stride 8, 16, 32
ANCHORS: tuple[tuple[tuple[float, float], ...], ...] = (
    ((10, 13), (16, 30), (33, 23)),
    ((30, 61), (62, 45), (59, 119)),
    ((116, 90), (156, 198), (373, 326)),
)
STRIDES = (8, 16, 32)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    out: np.ndarray = 0.5 * (1.0 + np.tanh(0.5 * x))  # overflow-free logistic
    return out


def decode_raw(
    outputs: Sequence[np.ndarray], anchors: np.ndarray | Sequence[object] = ANCHORS, strides: Sequence[int] = STRIDES
) -> np.ndarray:
    """Raw head logits, each (B, anchors, H, W, 5 + classes), to (B, N, 5 + classes): cx, cy, w, h (input pixels),
    objectness and class probabilities, with YOLOv7's parameterization
    (``xy = (2 sigmoid(t) - 0.5 + cell) * stride``, ``wh = (2 sigmoid(t))^2 * anchor``)."""
    anc = np.asarray(anchors, dtype=np.float64)
    if len(outputs) != len(strides) or anc.shape[:1] != (len(outputs),):
        raise ValueError(f"{len(outputs)} raw outputs need as many strides and anchor sets, got {len(strides)}")
    rows = []
    for k, y in enumerate(outputs):
        b, na, h, w, no = y.shape
        s = _sigmoid(y.astype(np.float64))
        gy, gx = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
        grid = np.stack([gx, gy], -1).reshape(1, 1, h, w, 2)
        xy = (s[..., :2] * 2.0 - 0.5 + grid) * strides[k]
        wh = (s[..., 2:4] * 2.0) ** 2 * anc[k].reshape(1, na, 1, 1, 2)
        rows.append(np.concatenate([xy, wh, s[..., 4:]], -1).reshape(b, -1, no))
    return np.concatenate(rows, 1).astype(np.float32)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of one box ``a`` (4,) with boxes ``b`` (N, 4), both x0, y0, x1, y1."""
    iw = (np.minimum(a[2], b[:, 2]) - np.maximum(a[0], b[:, 0])).clip(0)
    ih = (np.minimum(a[3], b[:, 3]) - np.maximum(a[1], b[:, 1])).clip(0)
    inter = iw * ih
    area_a = (a[2] - a[0]) * (a[3] - a[1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    out: np.ndarray = inter / (area_a + area_b - inter + 1e-9)
    return out


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression on (N, 4) x0, y0, x1, y1 boxes: the indices kept, best score first."""
    order = np.argsort(-np.asarray(scores), kind="stable")
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        order = rest[box_iou(boxes[i], boxes[rest]) <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def postprocess(
    decoded: np.ndarray,
    conf_threshold: float = 0.25,
    iou_threshold: float = 0.45,
    max_det: int = 100,
    max_nms: int = 3000,
) -> list[np.ndarray]:
    """Per image (K, 6) float32: x0, y0, x1, y1 (input pixels), score (objectness x class probability), class;
    best first. ``decoded`` is (B, N, 5 + classes) as :func:`decode_raw` returns; a one-class model may have no
    class column. At most ``max_nms`` boxes (highest scores) enter the NMS, as YOLOv7 does."""
    d_all = np.asarray(decoded, dtype=np.float32)
    if d_all.ndim != 3 or d_all.shape[2] < 5:
        raise ValueError(f"decoded boxes must be (B, N, 5 + classes), got {d_all.shape}")
    out = []
    for d in d_all:
        if d.shape[1] > 5 and d[:, 5:].max(initial=0.0) <= 1.0:
            # a score is objectness x a class probability <= 1: a row whose objectness is not above the
            # threshold cannot pass it. Dropping those first leaves the same rows, in the same order, and the
            # same floats, for a fraction of the work (most of a frame's 1,260 rows are background)
            d = d[d[:, 4] > conf_threshold]
        cls_p = d[:, 5:] if d.shape[1] > 5 else np.ones_like(d[:, 4:5])
        joint = d[:, 4:5] * cls_p
        cls = joint.argmax(1)
        score = joint[np.arange(len(d)), cls]
        m = np.flatnonzero(score > conf_threshold)
        if len(m) > max_nms:
            m = m[np.argsort(-score[m], kind="stable")[:max_nms]]
        d, score, cls = d[m], score[m], cls[m]
        xyxy = np.concatenate([d[:, :2] - d[:, 2:4] / 2, d[:, :2] + d[:, 2:4] / 2], 1)
        # class-aware NMS: shift each class's boxes apart so that boxes of different classes never overlap
        keep = nms(xyxy + cls[:, None].astype(np.float32) * 4096.0, score, iou_threshold)[:max_det]
        out.append(np.concatenate([xyxy[keep], score[keep, None], cls[keep, None].astype(np.float32)], 1))
    return out
