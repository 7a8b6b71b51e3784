"""YOLO post-processing in NumPy (no PyTorch needed at inference): decoding of raw head outputs, score filtering and
greedy class-aware non-maximum suppression. Boxes are in the network's input pixels (x right, y down)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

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


@njit(cache=True)
def _select(d: np.ndarray, conf: float, iou: float, max_det: int, max_nms: int) -> np.ndarray:
    """One image's (N, 5 + classes) float32 rows to its (K, 6) kept boxes: the joint score of each row's best class
    (the first of equals), those above ``conf``, the ``max_nms`` best of them, then greedy class-aware NMS. Every
    product, difference and ratio is float32, as NumPy computes them on float32 arrays (the thresholds rounded to
    float32, as NumPy does with a Python float against a float32 array), so the boxes, their order and their
    scores are the reference's (:func:`hybridnav.perception.reference.postprocess_reference`)."""
    n, no = d.shape
    conf32, iou32 = np.float32(conf), np.float32(iou)
    half, shift, eps, zero = np.float32(0.5), np.float32(4096.0), np.float32(1e-9), np.float32(0.0)
    rows = np.empty(n, dtype=np.int64)
    scores = np.empty(n, dtype=np.float32)
    classes = np.empty(n, dtype=np.int64)
    k = 0
    for r in range(n):
        obj = d[r, 4]
        best, cls = obj, 0  # a one-class model without class columns: the objectness itself
        if no > 5:
            best = obj * d[r, 5]
            for c in range(1, no - 5):
                joint = obj * d[r, 5 + c]
                if joint > best:
                    best, cls = joint, c
        if best > conf32:
            rows[k], scores[k], classes[k] = r, best, cls
            k += 1
    order = np.argsort(-scores[:k], kind="mergesort")[:max_nms]
    m = order.shape[0]
    box = np.empty((m, 4), dtype=np.float32)  # x0, y0, x1, y1, each class shifted apart
    for q in range(m):
        r, off = rows[order[q]], np.float32(classes[order[q]]) * shift
        box[q, 0] = d[r, 0] - d[r, 2] * half + off
        box[q, 1] = d[r, 1] - d[r, 3] * half + off
        box[q, 2] = d[r, 0] + d[r, 2] * half + off
        box[q, 3] = d[r, 1] + d[r, 3] * half + off
    alive = np.ones(m, dtype=np.bool_)
    out = np.empty((min(m, max_det), 6), dtype=np.float32)
    kept = 0
    for q in range(m):
        if not alive[q] or kept == max_det:
            continue
        r, c = rows[order[q]], classes[order[q]]
        out[kept, 0] = d[r, 0] - d[r, 2] * half
        out[kept, 1] = d[r, 1] - d[r, 3] * half
        out[kept, 2] = d[r, 0] + d[r, 2] * half
        out[kept, 3] = d[r, 1] + d[r, 3] * half
        out[kept, 4] = scores[order[q]]
        out[kept, 5] = np.float32(c)
        kept += 1
        area = (box[q, 2] - box[q, 0]) * (box[q, 3] - box[q, 1])
        for p in range(q + 1, m):
            if not alive[p]:
                continue
            iw = max(min(box[q, 2], box[p, 2]) - max(box[q, 0], box[p, 0]), zero)
            ih = max(min(box[q, 3], box[p, 3]) - max(box[q, 1], box[p, 1]), zero)
            inter = iw * ih
            other = (box[p, 2] - box[p, 0]) * (box[p, 3] - box[p, 1])
            if not inter / (area + other - inter + eps) <= iou32:
                alive[p] = False
    return out[:kept]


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
    return [
        _select(np.ascontiguousarray(d), float(conf_threshold), float(iou_threshold), max_det, max_nms) for d in d_all
    ]
